// Prints Foxglove's published JSON Schemas (from @foxglove/schemas) for the given names.
import { createRequire } from "node:module";
const require = createRequire(import.meta.url);
const schemas = require("@foxglove/schemas/jsonschema");
const out = {};
for (const name of process.argv.slice(2)) out[name] = schemas[name];
console.log(JSON.stringify(out));
