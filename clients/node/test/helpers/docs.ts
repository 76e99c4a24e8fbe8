/**
 * Runs the TypeScript blocks of a Markdown file as one program, so that documentation
 * cannot drift: the ```ts blocks in order, their imports gathered at the top, the
 * default addresses replaced by a test server's, type-checked by `tsc` (strict) and run
 * with node. The blocks import the package by name (`territory-client`) as a user's code
 * does: a program inside this package resolves that name to the package itself.
 */

import { execFile } from "node:child_process";
import { copyFileSync, mkdirSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { promisify } from "node:util";

import { PACKAGE_ROOT } from "./server.js";

const run = promisify(execFile);

/** The ```ts blocks of a Markdown file, in order. */
export function tsBlocks(markdown: string): string[] {
  return [...markdown.matchAll(/```ts\n([\s\S]*?)\n```/g)].map((m) => m[1] as string);
}

const IMPORT = /^import\s+(type\s+)?(?:\{([\s\S]*?)\}|(\w+))\s+from\s+"([^"]+)";[^\n]*\n?/gm;

/**
 * One module of the blocks: every `import ... from "m";` of every block gathered at the
 * top (one per module, its names merged), then the blocks' code in order. `scoped`: each
 * block's code in a scope of its own (`{ ... }`), for blocks written to run alone, each
 * with its own clients (a README's), as opposed to steps that build on each other (the
 * tutorial's).
 */
export function program(blocks: string[], options: { scoped?: boolean } = {}): string {
  const named = new Map<string, Map<string, boolean>>(); // module -> name -> type only
  const defaults = new Map<string, string>();
  const bodies = blocks.map((block) =>
    block.replace(IMPORT, (_all, typeOnly: string | undefined, names: string | undefined, def: string | undefined, from: string) => {
      if (def) defaults.set(from, def);
      const set = named.get(from) ?? new Map<string, boolean>();
      for (const raw of (names ?? "").split(",")) {
        const name = raw.trim();
        if (!name) continue;
        const isType = Boolean(typeOnly) || name.startsWith("type ");
        const bare = name.replace(/^type\s+/, "");
        set.set(bare, (set.get(bare) ?? true) && isType);
      }
      named.set(from, set);
      return "";
    }),
  );
  const imports: string[] = [];
  for (const [from, def] of defaults) imports.push(`import ${def} from "${from}";`);
  for (const [from, names] of named) {
    if (names.size === 0) continue;
    const list = [...names].map(([n, t]) => (t ? `type ${n}` : n)).join(", ");
    imports.push(`import { ${list} } from "${from}";`);
  }
  const code = bodies.map((b, i) => `// ----- block ${i + 1}\n${options.scoped ? `{\n${b}\n}` : b}`);
  return `${imports.join("\n")}\n\n${code.join("\n\n")}\n`;
}

/** The addresses a document's code uses, replaced by a test server's. */
export function withServer(source: string, server: { http: string; grpc: string }): string {
  return source.replaceAll("http://127.0.0.1:8080", server.http).replaceAll("127.0.0.1:50051", server.grpc);
}

/** A tsconfig for a user's program that imports `territory-client`. */
export const USER_TSCONFIG = {
  compilerOptions: {
    target: "ES2022",
    module: "NodeNext",
    moduleResolution: "NodeNext",
    lib: ["ES2022"],
    types: ["node"],
    strict: true,
    skipLibCheck: true,
  },
};

/**
 * Writes `source` as `main.ts` in a fresh folder under this package's `dist/`, with a
 * copy of `examples/agent.ts` beside it (as `agent.ts`), type-checks and compiles it
 * with the package's `tsc`, runs it, and resolves with its output.
 */
export async function compileAndRun(name: string, source: string, timeoutMs = 120_000): Promise<{ stdout: string; stderr: string }> {
  const dir = join(PACKAGE_ROOT, "dist", "docs-run", `${name}-${process.pid}`);
  rmSync(dir, { recursive: true, force: true });
  mkdirSync(dir, { recursive: true });
  writeFileSync(join(dir, "main.ts"), source);
  copyFileSync(join(PACKAGE_ROOT, "examples", "agent.ts"), join(dir, "agent.ts"));
  writeFileSync(join(dir, "tsconfig.json"), JSON.stringify({ ...USER_TSCONFIG, files: ["main.ts", "agent.ts"] }, null, 2));
  const tsc = join(PACKAGE_ROOT, "node_modules", "typescript", "bin", "tsc");
  try {
    await run(process.execPath, [tsc, "-p", join(dir, "tsconfig.json")], { timeout: 60_000 });
  } catch (e) {
    const x = e as { stdout?: string; stderr?: string };
    throw new Error(`${name}: tsc refused the program:\n${x.stdout ?? ""}${x.stderr ?? ""}\n--- main.ts\n${numbered(source)}`);
  }
  try {
    return await run(process.execPath, [join(dir, "main.js")], { timeout: timeoutMs, cwd: dir });
  } catch (e) {
    const x = e as { stdout?: string; stderr?: string };
    throw new Error(`${name}: the program failed:\n${x.stderr ?? ""}\n--- stdout\n${x.stdout ?? ""}`);
  }
}

function numbered(source: string): string {
  return source
    .split("\n")
    .map((line, i) => `${String(i + 1).padStart(4)}  ${line}`)
    .join("\n");
}

/** The text of a file of the repository. */
export function readDoc(path: string): string {
  return readFileSync(path, "utf8");
}
