#!/usr/bin/env node
/**
 * Plays a whole match over the gRPC `Play` stream: the greedy agent of `agent.ts` in one
 * seat, a server policy in the other. Prints each episode's outcome and a summary.
 *
 *   node dist/examples/play.js --url 127.0.0.1:50051 --episodes 20 --policy minimax-q
 *
 * `node dist/examples/play.js --help` lists the flags.
 */

import { realpathSync } from "node:fs";
import { pathToFileURL } from "node:url";
import { parseArgs } from "node:util";

import {
  DEFAULT_GRPC,
  grpcAddress,
  GrpcClient,
  type OutcomeKind,
  type PlayEnd,
  policyName,
  type Role,
  TerritoryError,
} from "territory-client";
import { agent } from "./agent.js";

const HELP = `Plays a match over the gRPC Play stream: a greedy agent against a server policy.

Usage: node dist/examples/play.js [options]

Options:
  --url ADDR        gRPC address of the server, host:port (default: $TERRITORY_GRPC or 127.0.0.1:50051)
  --episodes N      episodes to play (default 10)
  --policy NAME     the opponent: a policy id or name; a short reference name
                    (nash, random, minimax-q, wolf-phc, q-learning) means
                    {preset}/{opponent's role}/NAME (default minimax-q)
  --role ROLE       the seat the agent plays: invader or defender (default invader)
  --preset NAME     the game of a short policy name (default paper-6x6)
  --seed N          seed of the episodes' starts (default 1)
  --reproducible    the opponent's moves draw from the seed too, so that the same
                    seed and agent replay the same match (never rated); otherwise
                    from a secret key, revealed as the match's draw_secret at its end
  --json            print one JSON summary instead of text
  -h, --help        this help

Exit status: 0 when the match was played, 1 when the server refused something, 2 for bad flags.`;

/** What the example is asked to do. */
export interface PlayConfig {
  url: string;
  episodes: number;
  policy: string;
  role: Role;
  preset: string;
  seed: number;
  /** The opponent's moves draw from the seed too. */
  reproducible?: boolean;
}

/** One finished episode. */
export interface EpisodeReport {
  episode: number;
  outcome: OutcomeKind;
  distance: number;
  steps: number;
  reward: number;
}

/** The whole match. */
export interface MatchReport {
  match_id: string;
  policy: string;
  role: Role;
  episodes: EpisodeReport[];
  captures: number;
  invasions: number;
  truncations: number;
  mean_distance: number | null;
  mean_reward: number | null;
  steps: number;
  seconds: number;
  /** The server's score when the match closed. */
  server_score: PlayEnd["match"]["score"];
  /** Whether the opponent's moves drew from the seed (`--reproducible`). */
  reproducible: boolean;
  /** The key of the opponent's draws, revealed when the match closed. */
  draw_secret: string | null;
}

/** Plays the match; `onEpisode` sees each episode as it ends. */
export async function playMatch(
  config: PlayConfig,
  onEpisode: (e: EpisodeReport) => void = () => {},
): Promise<MatchReport> {
  const client = new GrpcClient(config.url);
  try {
    const opponent: Role = config.role === "invader" ? "defender" : "invader";
    const name = policyName(config.policy, config.preset, opponent);
    const { policy, document } = await client.getPolicy(name);
    if (policy.role !== opponent) {
      throw new TerritoryError(
        "policy_mismatch",
        `${policy.name} plays the ${policy.role}; the agent plays the ${config.role}, so pick a ${opponent} policy`,
        { transport: "grpc" },
      );
    }
    const game = policy.game === "custom" ? { game: document["game"] as never } : { preset: policy.game };
    const created = await client.createMatch({
      ...game,
      [config.role]: "remote",
      [opponent]: policy.id,
      seed: config.seed,
      reproducible: config.reproducible ?? false,
    });
    const started = performance.now();
    const session = await client.play(created.id, created.token);
    const episodes: EpisodeReport[] = [];
    let steps = 0;
    try {
      let observation = session.observation;
      for (let n = 1; n <= config.episodes; n++) {
        if (n > 1) observation = await session.reset();
        let reward = 0;
        for (;;) {
          const result = await session.act(agent(observation, session.match.game));
          steps++;
          reward += result.reward;
          observation = result.observation;
          if (result.done && result.outcome) {
            const report = {
              episode: observation.episode,
              outcome: result.outcome.kind,
              distance: result.outcome.distance,
              steps: observation.step,
              reward,
            };
            episodes.push(report);
            onEpisode(report);
            break;
          }
          if (result.match_status !== "open") {
            throw new TerritoryError("match_over", `the match is ${result.match_status}`, { transport: "stream" });
          }
        }
      }
    } catch (e) {
      session.cancel();
      throw e;
    }
    const end = await session.close();
    const seconds = (performance.now() - started) / 1000;
    const count = (k: OutcomeKind) => episodes.filter((e) => e.outcome === k).length;
    const mean = (f: (e: EpisodeReport) => number) =>
      episodes.length === 0 ? null : episodes.reduce((s, e) => s + f(e), 0) / episodes.length;
    return {
      match_id: created.id,
      policy: policy.name,
      role: config.role,
      episodes,
      captures: count("capture"),
      invasions: count("invasion"),
      truncations: count("truncated"),
      mean_distance: mean((e) => e.distance),
      mean_reward: mean((e) => e.reward),
      steps,
      seconds,
      server_score: end.match.score,
      reproducible: end.match.reproducible,
      draw_secret: end.match.draw_secret,
    };
  } finally {
    client.close();
  }
}

/** The flags, or a message saying what is wrong with them. */
export function parseFlags(argv: string[]): { help: true } | { json: boolean; config: PlayConfig } {
  const { values } = parseArgs({
    args: argv,
    strict: true,
    options: {
      url: { type: "string" },
      episodes: { type: "string", default: "10" },
      policy: { type: "string", default: "minimax-q" },
      role: { type: "string", default: "invader" },
      preset: { type: "string", default: "paper-6x6" },
      seed: { type: "string", default: "1" },
      reproducible: { type: "boolean", default: false },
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
  if (values.role !== "invader" && values.role !== "defender") {
    throw new Error(`--role must be invader or defender, got ${values.role}`);
  }
  return {
    json: values.json,
    config: {
      url: grpcAddress(values.url ?? process.env["TERRITORY_GRPC"] ?? DEFAULT_GRPC),
      episodes: integer("episodes", values.episodes, 1),
      policy: values.policy,
      role: values.role,
      preset: values.preset,
      seed: integer("seed", values.seed, 0),
      reproducible: values.reproducible,
    },
  };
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
  try {
    const report = await playMatch(config, (e) => {
      if (!json) {
        console.log(
          `episode ${e.episode}: ${e.outcome} at distance ${e.distance} after ${e.steps} steps (reward ${e.reward})`,
        );
      }
    });
    if (json) {
      console.log(JSON.stringify(report));
    } else {
      const fmt = (x: number | null) => (x === null ? "-" : x.toFixed(2));
      console.log(
        `summary: ${report.episodes.length} episodes as the ${report.role} against ${report.policy}: ` +
          `${report.captures} captures, ${report.invasions} invasions, ${report.truncations} truncated; ` +
          `mean terminal distance ${fmt(report.mean_distance)}, mean reward ${fmt(report.mean_reward)}; ` +
          `${report.steps} steps in ${report.seconds.toFixed(2)} s (match ${report.match_id})`,
      );
    }
    return 0;
  } catch (e) {
    console.error(`error: ${errorLine(e)}`);
    return 1;
  }
}

/**
 * The error as one line, its advice fitted to this program: it plays over gRPC only, so
 * a REST address is answered with the flag to pass, not with the client's advice to use
 * a RestClient, which this program cannot.
 */
export function errorLine(e: unknown): string {
  if (!(e instanceof TerritoryError)) return e instanceof Error ? e.message : String(e);
  let message = e.message;
  if (e.code === "wrong_port") {
    message = message.replace(/ For the REST API, use new RestClient\([^)]*\)\.$/, "");
    message += ` This example plays over gRPC: pass the gRPC address, --url ${DEFAULT_GRPC} (or the address \`territory serve --grpc\` listens on).`;
  } else if (e.code === "unavailable" || e.code === "connection_failed") {
    message = message.replace(/or pass the address of a running server \(host:port of its gRPC port\)$/, "or pass its gRPC address with --url host:port");
  }
  return `${e.code}: ${message}`;
}

// Run as a program (also through npm's `territory-play` link), not when imported.
if (process.argv[1] && import.meta.url === pathToFileURL(realpathSync(process.argv[1])).href) {
  process.exitCode = await main(process.argv.slice(2));
}
