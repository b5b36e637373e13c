// Decode every message of dalog recordings as Foxglove would, and check it against the
// JSON Schema of its channel (ajv, draft 2020-12).
//
//   node validate.mjs FILE.mcap ...
//
// Reads each file with @mcap/core's streaming reader (every complete record, also of a
// live, unindexed or unfinished file; zstd/lz4 chunks through @mcap/support), compiles
// each channel's schema once, decodes each message as UTF-8 JSON and validates it. Prints
// one JSON line per file: {"file", "messages", "invalid", "errors": [first few]}; exits 1
// if any message is invalid, a schema does not compile, or a channel is not jsonschema/json.
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import Ajv2020 from "ajv/dist/2020.js";

const decompressHandlers = await loadDecompressHandlers();
let failed = false;
for (const file of process.argv.slice(2)) {
  const ajv = new Ajv2020({ strict: false, allErrors: false });
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(new Uint8Array(readFileSync(file)));
  const schemas = new Map();
  const validators = new Map();
  const compiled = new Map();
  const topics = new Map();
  const decoder = new TextDecoder("utf-8", { fatal: true });
  const result = { file, messages: 0, invalid: 0, errors: [], topics: {} };
  for (let record; (record = reader.nextRecord()) !== undefined; ) {
    if (record.type === "Schema") {
      schemas.set(record.id, record);
    } else if (record.type === "Channel") {
      if (validators.has(record.id)) continue; // repeated in the summary section
      const schema = schemas.get(record.schemaId);
      if (!schema || schema.encoding !== "jsonschema" || record.messageEncoding !== "json") {
        result.errors.push(`${record.topic}: not a jsonschema/json channel`);
        failed = true;
        continue;
      }
      try {
        if (!compiled.has(schema.id)) {
          compiled.set(schema.id, ajv.compile(JSON.parse(decoder.decode(schema.data))));
        }
        validators.set(record.id, compiled.get(schema.id));
        topics.set(record.id, record.topic);
      } catch (err) {
        result.errors.push(`${record.topic}: schema does not compile: ${err.message}`);
        failed = true;
      }
    } else if (record.type === "Message") {
      result.messages += 1;
      const topic = topics.get(record.channelId) ?? "?";
      result.topics[topic] = (result.topics[topic] ?? 0) + 1;
      const validate = validators.get(record.channelId);
      let ok = false;
      let why = "no schema";
      if (validate) {
        try {
          ok = validate(JSON.parse(decoder.decode(record.data)));
          why = ok ? "" : ajv.errorsText(validate.errors);
        } catch (err) {
          why = `not JSON: ${err.message}`;
        }
      }
      if (!ok) {
        result.invalid += 1;
        if (result.errors.length < 5) result.errors.push(`channel ${record.channelId}: ${why}`);
      }
    }
  }
  if (result.invalid > 0) failed = true;
  console.log(JSON.stringify(result));
}
process.exit(failed ? 1 : 0);
