// Khronos glTF validator (npm gltf-validator) on each GLB named on the command line.
// Prints one JSON line per file: {"file", "numErrors", "numWarnings", "numInfos", "messages"}.
const path = require('path');
const fs = require('fs');
const validator = require(process.env.GLTF_VALIDATOR || 'gltf-validator');

(async () => {
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
      uri: path.basename(file), maxIssues: 100,
    });
    const issues = report.issues;
    console.log(JSON.stringify({file, numErrors: issues.numErrors, numWarnings: issues.numWarnings,
      numInfos: issues.numInfos, messages: issues.messages}));
  }
})().catch((e) => { console.error(e); process.exit(2); });
