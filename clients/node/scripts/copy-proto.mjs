// Copies the repository's proto/territory/v1/territory.proto into this package's proto/,
// so that a packed package (npm pack) carries the API definition it was built against.
// At run time the client still prefers the repository's copy when it is there (see
// src/proto.ts), so a checkout always speaks the current API.
import { copyFileSync, existsSync, mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const pkg = join(dirname(fileURLToPath(import.meta.url)), "..");
const relative = join("proto", "territory", "v1", "territory.proto");
const source = join(pkg, "..", "..", relative);
const target = join(pkg, relative);

if (existsSync(source)) {
  mkdirSync(dirname(target), { recursive: true });
  copyFileSync(source, target);
} else if (!existsSync(target)) {
  console.error(`copy-proto: neither ${source} nor ${target} exists`);
  process.exit(1);
}
