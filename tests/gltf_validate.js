// Validates glTF files with the Khronos glTF-Validator (npm `gltf-validator`), printing one
// JSON line per file: {"file", "errors", "warnings", "codes": {code: count}}. Run by
// tests/gltf.rs when FOOTFALL_GLTF_VALIDATOR names the folder the package is installed in.
const path = require('path');
const validator = require(path.join(process.env.FOOTFALL_GLTF_VALIDATOR, 'node_modules', 'gltf-validator'));
const fs = require('fs');
(async () => {
  for (const f of process.argv.slice(2)) {
    const r = await validator.validateBytes(new Uint8Array(fs.readFileSync(f)));
    const codes = {};
    for (const m of r.issues.messages) {
      if (m.severity <= 1) codes[m.code] = (codes[m.code] || 0) + 1;
    }
    console.log(JSON.stringify({ file: f, errors: r.issues.numErrors, warnings: r.issues.numWarnings, codes }));
  }
})().catch((e) => { console.error(e); process.exit(1); });
