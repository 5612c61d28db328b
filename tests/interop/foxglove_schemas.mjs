// Writes the official JSON schemas of the Foxglove well-known types that the scene
// topics use, from the npm package @foxglove/schemas (as package-lock.json pins it),
// into DIR as <name>.json (e.g. foxglove.SceneUpdate.json).
//
//   node foxglove_schemas.mjs DIR
import { createRequire } from "node:module";
import { mkdirSync, writeFileSync, readFileSync } from "node:fs";
import { join } from "node:path";

const require = createRequire(import.meta.url);
const schemas = require("@foxglove/schemas/jsonschema");
const version = JSON.parse(
  readFileSync(new URL("node_modules/@foxglove/schemas/package.json", import.meta.url)),
).version;

const dir = process.argv[2];
if (!dir) {
  console.error("usage: node foxglove_schemas.mjs DIR");
  process.exit(2);
}
mkdirSync(dir, { recursive: true });
const names = ["SceneUpdate", "FrameTransforms"];
for (const name of names) {
  const schema = schemas[name];
  if (!schema || schema.title !== `foxglove.${name}`) {
    console.error(`@foxglove/schemas ${version} has no JSON schema foxglove.${name}`);
    process.exit(2);
  }
  writeFileSync(join(dir, `foxglove.${name}.json`), JSON.stringify(schema));
}
console.log(`@foxglove/schemas ${version}: ${names.map((n) => `foxglove.${n}`).join(", ")}`);
