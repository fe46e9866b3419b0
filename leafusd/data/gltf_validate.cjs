// Validate glTF assets with the Khronos glTF-Validator; print one JSON report per file on stdout.
// usage: NODE_PATH=<folder holding gltf-validator> node gltf_validate.cjs FILE...
// (a .gltf's .bin and images are read beside it). CommonJS, so that NODE_PATH finds the module. A file that the
// validator cannot read at all gets {"uri": ..., "error": ...} instead of a report.
const fs = require("node:fs/promises");
const path = require("node:path");
const validator = require("gltf-validator");

(async () => {
  for (const file of process.argv.slice(2)) {
    let report;
    try {
      const bytes = new Uint8Array(await fs.readFile(file));
      report = await validator.validateBytes(bytes, {
        uri: file,
        maxIssues: 0,
        externalResourceFunction: (uri) =>
          fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
      });
    } catch (e) {
      report = { uri: file, error: String(e && e.message ? e.message : e) };  // one bad file, not the whole run
    }
    process.stdout.write(JSON.stringify(report) + "\n");
  }
})().catch((e) => {
  process.stderr.write(String(e && e.stack ? e.stack : e) + "\n");
  process.exit(1);
});
