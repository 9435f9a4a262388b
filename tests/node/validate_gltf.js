// Khronos glTF validator on one .glb / .gltf: prints its report (JSON) on stdout.
//   node tests/node/validate_gltf.js FILE
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

const file = process.argv[2];
const data = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(data, {
  uri: path.basename(file),
  maxIssues: 200,
  externalResourceFunction: (uri) =>
    new Promise((resolve, reject) => {
      fs.readFile(path.join(path.dirname(file), decodeURIComponent(uri)), (err, d) =>
        err ? reject(err.toString()) : resolve(new Uint8Array(d)));
    }),
}).then((report) => {
  console.log(JSON.stringify(report));
}).catch((err) => {
  console.error(String(err));
  process.exit(1);
});
