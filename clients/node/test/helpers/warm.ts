/**
 * `node dist/test/helpers/warm.js DB`: starts a server once on the database file DB (its
 * first start trains and stores the reference policies), then stops it. Test servers
 * started with `TERRITORY_TEST_SEED_DB=DB` then begin from a copy and are ready at once.
 */

import { startServer } from "./server.js";

const db = process.argv[2];
if (!db) {
  console.error("usage: node dist/test/helpers/warm.js DB");
  process.exit(2);
}
const started = Date.now();
const server = await startServer({ db, keepDb: true });
await server.stop();
console.log(`warm: ${db} ready in ${((Date.now() - started) / 1000).toFixed(1)} s`);
