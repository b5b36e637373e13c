// Foxglove's own JSON Schemas of the media messages dalog records (@foxglove/schemas), by
// name, as one JSON object: the test compares them with the copies dalog bundles.
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const schemas = require("@foxglove/schemas/jsonschema");
const out = {};
for (const name of process.argv.slice(2)) out[name] = schemas[name];
console.log(JSON.stringify(out));
