// The package ships the API definition it speaks: proto/territory/v1/territory.proto. The
// repository's proto/territory/v1/territory.proto is the only copy under version control;
// the package's is a build output (ignored by git), written by this script before every
// build (`prebuild` in package.json, so also before `npm pack`, whose `prepack` builds).
//
//   node scripts/copy-proto.mjs    (npm run sync-proto)
//
// In a checkout (clients/node inside the repository) it copies the repository's proto into
// the package. In a copy of the folder made after a build (no repository around it) it
// keeps the copy that build wrote, so that the copy alone builds and packs. With neither,
// it fails with one line saying what to run.
import { copyFileSync, existsSync, mkdirSync, readFileSync } from "node:fs";
import { dirname, join, relative } from "node:path";
import { fileURLToPath } from "node:url";

const pkg = join(dirname(fileURLToPath(import.meta.url)), "..");
const file = join("proto", "territory", "v1", "territory.proto");
const source = join(pkg, "..", "..", file);
const target = join(pkg, file);
const shown = (p) => relative(process.cwd(), p) || ".";

if (existsSync(source)) {
  mkdirSync(dirname(target), { recursive: true });
  if (existsSync(target) && readFileSync(source).equals(readFileSync(target))) {
    console.log(`copy-proto: ${shown(target)} is the repository's ${shown(source)}`);
  } else {
    copyFileSync(source, target);
    console.log(`copy-proto: copied ${shown(source)} to ${shown(target)}`);
  }
} else if (existsSync(target)) {
  console.log(`copy-proto: no repository around the package; keeping the copy a build wrote, ${shown(target)}`);
} else {
  console.error(
    `copy-proto: no proto to ship: neither ${shown(source)} (the repository's) nor ${shown(target)} (written by a build) exists; ` +
      "run `npm run build` in clients/node inside a checkout of the repository, then copy the folder",
  );
  process.exit(1);
}
