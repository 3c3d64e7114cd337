#!/usr/bin/env node
// Runs the Khronos glTF-Validator (npm gltf-validator) on each file given and
// prints one JSON array of its reports on stdout.
// External resources are read only from the asset's own folder: the tests
// must never touch the network or files outside the asset.
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function validateFile(file) {
  const folder = path.resolve(path.dirname(file));
  const bytes = new Uint8Array(fs.readFileSync(file));
  return validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
      const resolved = path.resolve(folder, decodeURIComponent(uri));
      if (!resolved.startsWith(folder + path.sep)) {
        reject(`refused to read ${uri}: outside the asset's folder`);
        return;
      }
      fs.readFile(resolved, (err, data) => (err ? reject(err.toString()) : resolve(data)));
    }),
  });
}

(async () => {
  const files = process.argv.slice(2);
  if (files.length === 0) {
    console.error('usage: khronos_validate.js FILE.gltf|FILE.glb ...');
    process.exit(2);
  }
  const reports = [];
  for (const file of files) {
    try {
      reports.push(await validateFile(file));
    } catch (error) {
      console.error(`${file}: ${error}`);
      process.exit(2);
    }
  }
  process.stdout.write(JSON.stringify(reports, null, 1));
})();
