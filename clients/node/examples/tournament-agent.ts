#!/usr/bin/env node
/**
 * Plays a tournament as a remote entrant: the greedy agent of `agent.ts` in every match
 * the server assigns, until the tournament ends. Prints each match and the final
 * standings.
 *
 *   node dist/examples/tournament-agent.js --url 127.0.0.1:50051 --tournament tr_... --token TOKEN
 *   node dist/examples/tournament-agent.js --url http://127.0.0.1:8080 --tournament tr_... --token TOKEN
 *   node dist/examples/tournament-agent.js --create --opponents minimax-q,random --episodes 20
 *
 * `node dist/examples/tournament-agent.js --help` lists the flags.
 */

import { realpathSync } from "node:fs";
import { pathToFileURL } from "node:url";
import { parseArgs } from "node:util";

import {
  type CompeteMatchResult,
  type CompeteSummary,
  DEFAULT_GRPC,
  DEFAULT_REST,
  grpcAddress,
  GrpcClient,
  RestClient,
  restUrl,
  type Standing,
  type TerritoryClient,
  TerritoryError,
  transportOf,
} from "territory-client";
import { agent } from "./agent.js";

const HELP = `Plays a tournament as a remote entrant with a greedy agent, until the tournament ends.

Usage: node dist/examples/tournament-agent.js --tournament ID --token TOKEN [options]
       node dist/examples/tournament-agent.js --create [options]

Options:
  --url ADDR          the server: host:port for gRPC (default: $TERRITORY_GRPC or
                      127.0.0.1:50051), http://host:port for REST (default: $TERRITORY_URL
                      or http://127.0.0.1:8080)
  --transport T       grpc (the Compete stream) or rest (long-poll and match calls);
                      default: rest when --url starts with http:// or https://, else grpc
  --tournament ID     the tournament to play
  --token TOKEN       the remote entrant's token (from the tournament's creation)
  --create            create a tournament first: the agent (entrant "greedy") against
                      --opponents, then play it
  --opponents LIST    with --create: reference policies, comma-separated
                      (nash, random, minimax-q, wolf-phc, q-learning; default minimax-q,random)
  --preset NAME       with --create: the game (default paper-6x6)
  --episodes N        with --create: episodes per pairing (default 20)
  --deadline MS       with --create: per-move deadline in milliseconds (default 5000)
  --seed N            with --create: the tournament's seed (default 1)
  --json              print one JSON summary at the end instead of text
  -h, --help          this help

Exit status: 0 when the tournament was played to its end, 1 when the server refused
something, 2 for bad flags, 130 when interrupted.`;

/** What the example is asked to do. */
export interface TournamentAgentConfig {
  url: string;
  transport: "grpc" | "rest";
  tournament: string | undefined;
  token: string | undefined;
  create:
    | { opponents: string[]; preset: string; episodes: number; deadlineMs: number; seed: number }
    | undefined;
}

/** The flags, or an error saying what is wrong with them. */
export function parseFlags(argv: string[]): { help: true } | { json: boolean; config: TournamentAgentConfig } {
  const { values } = parseArgs({
    args: argv,
    strict: true,
    options: {
      url: { type: "string" },
      transport: { type: "string" },
      tournament: { type: "string" },
      token: { type: "string" },
      create: { type: "boolean", default: false },
      // No defaults here: given without --create, they would do nothing (refused below).
      opponents: { type: "string" },
      preset: { type: "string" },
      episodes: { type: "string" },
      deadline: { type: "string" },
      seed: { type: "string" },
      json: { type: "boolean", default: false },
      help: { type: "boolean", short: "h", default: false },
    },
  });
  if (values.help) return { help: true };
  const integer = (flag: string, text: string, min: number) => {
    const n = Number(text);
    if (!Number.isSafeInteger(n) || n < min) throw new Error(`--${flag} must be an integer >= ${min}, got ${text}`);
    return n;
  };
  const transport = values.transport ?? transportOf(values.url);
  if (transport !== "grpc" && transport !== "rest") {
    throw new Error(`--transport must be grpc or rest, got ${transport}`);
  }
  const given =
    values.url ??
    (transport === "grpc"
      ? (process.env["TERRITORY_GRPC"] ?? DEFAULT_GRPC)
      : (process.env["TERRITORY_URL"] ?? DEFAULT_REST));
  // Either form is read for the transport (the address rule of address.ts).
  const url = transport === "grpc" ? grpcAddress(given) : restUrl(given);
  if (values.create) {
    if (values.tournament !== undefined || values.token !== undefined) {
      throw new Error("--create makes its own tournament: leave out --tournament and --token");
    }
    const opponents = (values.opponents ?? "minimax-q,random").split(",").map((s) => s.trim()).filter((s) => s !== "");
    if (opponents.length === 0) throw new Error("--opponents needs at least one policy");
    return {
      json: values.json,
      config: {
        url,
        transport,
        tournament: undefined,
        token: undefined,
        create: {
          opponents,
          preset: values.preset ?? "paper-6x6",
          episodes: integer("episodes", values.episodes ?? "20", 1),
          deadlineMs: integer("deadline", values.deadline ?? "5000", 1),
          seed: integer("seed", values.seed ?? "1", 0),
        },
      },
    };
  }
  const createOnly = (["opponents", "preset", "episodes", "deadline", "seed"] as const).filter((f) => values[f] !== undefined);
  if (createOnly.length > 0) {
    throw new Error(
      `${createOnly.map((f) => `--${f}`).join(", ")} ${createOnly.length > 1 ? "shape" : "shapes"} the tournament --create makes: ` +
        "pass --create, or leave them out to join the tournament of --tournament",
    );
  }
  if (values.tournament === undefined || values.token === undefined) {
    throw new Error("give --tournament and --token (or --create)");
  }
  return {
    json: values.json,
    config: { url, transport, tournament: values.tournament, token: values.token, create: undefined },
  };
}

/** The client of the configured transport. */
function clientOf(config: TournamentAgentConfig): TerritoryClient {
  return config.transport === "grpc" ? new GrpcClient(config.url) : new RestClient(config.url);
}

/** One line per match. */
export function matchLine(n: number, r: CompeteMatchResult): string {
  const mean = r.mean_distance === null ? "-" : r.mean_distance.toFixed(2);
  const forfeit = r.forfeited_by === null ? "" : ` (forfeited by the ${r.forfeited_by})`;
  return (
    `match ${n} (pairing ${r.match.pairing}, ${r.match.match_id}): ${r.match.role} against ${r.match.opponent}: ` +
    `${r.status}${forfeit}, ${r.episodes} episodes, mean distance ${mean}; ` +
    `${r.moves} moves, ${r.refused} refused, ${r.timeouts} timeouts`
  );
}

/** A role's standings as a table. */
export function standingsTable(rows: Standing[]): string[] {
  const fmt = (x: number | null, digits = 2) => (x === null ? "-" : x.toFixed(digits));
  const pct = (x: number | null) => (x === null ? "-" : `${Math.round(x * 100)}%`);
  const table = [
    ["#", "entrant", "episodes", "mean distance", "95% interval", "captures", "invasions", "timeouts", "forfeits", "rating"],
    ...rows.map((s, i) => [
      String(i + 1),
      s.name,
      String(s.episodes),
      fmt(s.mean_distance),
      s.ci95 === null ? "-" : `${fmt(s.ci95[0])}..${fmt(s.ci95[1])}`,
      pct(s.capture_rate),
      pct(s.invasion_rate),
      String(s.timeouts),
      String(s.forfeits),
      s.rating === null ? "-" : `${fmt(s.rating)} ± ${fmt(s.rating_se)}`,
    ]),
  ];
  const widths = table[0]!.map((_, c) => Math.max(...table.map((row) => row[c]!.length)));
  return table.map((row) => "  " + row.map((cell, c) => cell.padEnd(widths[c]!)).join("  ").trimEnd());
}

/**
 * Plays the tournament (creating it first with `--create`); `print` sees each line of
 * the text report as it comes.
 */
export async function playTournament(
  config: TournamentAgentConfig,
  print: (line: string) => void = () => {},
  signal?: AbortSignal,
): Promise<CompeteSummary> {
  const client = clientOf(config);
  try {
    let { tournament, token } = config;
    if (config.create) {
      const c = config.create;
      const created = await client.createTournament({
        preset: c.preset,
        episodes: c.episodes,
        seed: c.seed,
        moveDeadlineMs: c.deadlineMs,
        entrants: [{ name: "greedy", remote: true }, ...c.opponents.map((p) => ({ name: p, policy: p }))],
      });
      tournament = created.id;
      token = created.tokens["greedy"];
      print(`created tournament ${created.id}: greedy against ${c.opponents.join(", ")}, ${c.episodes} episodes a pairing`);
    }
    print(`playing tournament ${tournament} over ${config.transport} at ${config.url}`);
    let n = 0;
    const summary = await client.compete(
      tournament as string,
      token as string,
      (observation, context) => agent(observation, context.game),
      { onMatchEnded: (r) => print(matchLine(++n, r)), ...(signal ? { signal } : {}) },
    );
    const t = summary.tournament;
    print(
      `tournament ${t.id} ${t.status}: ${summary.entrant} played ${summary.matches.length} matches, ` +
        `${summary.moves} moves in ${summary.seconds.toFixed(2)} s; ${t.progress.done}/${t.progress.total} pairings` +
        (t.progress.failed === 0 ? "" : ` (${t.progress.failed} failed)`) +
        (t.nash_distance === null ? "" : `, Nash distance ${t.nash_distance.toFixed(2)}`),
    );
    print("defenders (farther is better):");
    standingsTable(t.standings.defender).forEach(print);
    print("invaders (nearer is better):");
    standingsTable(t.standings.invader).forEach(print);
    return summary;
  } finally {
    client.close();
  }
}

/** The command line: returns the exit status. */
export async function main(argv: string[]): Promise<number> {
  let flags: ReturnType<typeof parseFlags>;
  try {
    flags = parseFlags(argv);
  } catch (e) {
    console.error(`error: ${e instanceof Error ? e.message : String(e)}\n\n${HELP}`);
    return 2;
  }
  if ("help" in flags) {
    console.log(HELP);
    return 0;
  }
  const { json, config } = flags;
  const stop = new AbortController();
  const onSigint = () => stop.abort();
  process.once("SIGINT", onSigint);
  try {
    const summary = await playTournament(config, json ? () => {} : (line) => console.log(line), stop.signal);
    if (json) console.log(JSON.stringify(summary));
    return 0;
  } catch (e) {
    if (stop.signal.aborted) {
      console.error("stopped");
      return 130;
    }
    const what = e instanceof TerritoryError ? `${e.code}: ${e.message}` : e instanceof Error ? e.message : String(e);
    console.error(`error: ${what}`);
    return 1;
  } finally {
    process.off("SIGINT", onSigint);
  }
}

// Run as a program (also through npm's `territory-tournament` link), not when imported.
if (process.argv[1] && import.meta.url === pathToFileURL(realpathSync(process.argv[1])).href) {
  process.exitCode = await main(process.argv.slice(2));
}
