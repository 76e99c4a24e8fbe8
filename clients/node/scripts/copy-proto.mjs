// The package ships the API definition it speaks: proto/territory/v1/territory.proto, a
// copy of the repository's proto/territory/v1/territory.proto, committed, so that a copy
// of this folder alone builds, packs and runs (see README.md).
//
//   node scripts/copy-proto.mjs           copies the repository's proto over the package's
//   node scripts/copy-proto.mjs --check   exits 1 when the two differ (CI runs this)
//
// Both need the repository around the package (clients/node inside a checkout).
import { copyFileSync, existsSync, mkdirSync, readFileSync } from "node:fs";
import { dirname, join, relative } from "node:path";
import { fileURLToPath } from "node:url";

const pkg = join(dirname(fileURLToPath(import.meta.url)), "..");
const file = join("proto", "territory", "v1", "territory.proto");
const source = join(pkg, "..", "..", file);
const target = join(pkg, file);
const check = process.argv.includes("--check");

if (!existsSync(source)) {
  console.error(`copy-proto: ${source} does not exist: run this in a checkout (clients/node inside the repository)`);
  process.exit(2);
}
if (check) {
  const same = existsSync(target) && readFileSync(source).equals(readFileSync(target));
  if (!same) {
    console.error(
      `copy-proto: ${relative(process.cwd(), target)} differs from ${relative(process.cwd(), source)}: ` +
        "run `npm run sync-proto` in clients/node and commit the copy",
    );
    process.exit(1);
  }
  console.log(`copy-proto: ${file} is the repository's`);
} else {
  mkdirSync(dirname(target), { recursive: true });
  copyFileSync(source, target);
  console.log(`copy-proto: copied ${relative(process.cwd(), source)} to ${relative(process.cwd(), target)}`);
}
