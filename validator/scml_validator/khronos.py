"""Run the Khronos glTF-Validator (npm ``gltf-validator`` under Node) and merge its messages.

Its messages join the report with their code prefixed ``KHRONOS_`` and their
own severity and pointer, as the 3d-tiles-validator nests glTF reports.
Resources are served to it from the asset's folder only.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

RUNNER = r"""
const fs = require('fs'), path = require('path');
const validator = require(process.env.SCML_GLTF_VALIDATOR);
const file = process.argv[1], folder = path.resolve(path.dirname(file));
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
  uri: path.basename(file), maxIssues: 0,
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    const target = path.resolve(folder, decodeURIComponent(uri));
    if (!target.startsWith(folder + path.sep)) { reject('outside the asset folder'); return; }
    fs.readFile(target, (err, data) => err ? reject(err.toString()) : resolve(data));
  }),
}).then((r) => process.stdout.write(JSON.stringify(r)), (e) => { console.error(String(e)); process.exit(2); });
"""


def find_module() -> Path | None:
    """The gltf-validator package: ``$SCML_GLTF_VALIDATOR``, or node_modules of the working folder or the repository."""
    candidates = [os.environ.get("SCML_GLTF_VALIDATOR"), Path.cwd() / "node_modules" / "gltf-validator",
                  Path(__file__).resolve().parents[2] / "node_modules" / "gltf-validator"]
    for candidate in candidates:
        if candidate and (Path(candidate) / "package.json").is_file():
            return Path(candidate)
    return None


def merge_khronos(report: dict, path: Path, timeout: float = 600) -> dict:
    """Run the Khronos validator on ``path`` and merge its messages into ``report`` (which is returned)."""
    node, module = shutil.which("node"), find_module()
    reason = None if node and module else ("Node.js is not installed" if not node else "the npm package gltf-validator is not installed")
    khronos = None
    if reason is None:
        try:
            result = subprocess.run([node, "-e", RUNNER, str(path)], capture_output=True, text=True, timeout=timeout,
                                    env={**os.environ, "SCML_GLTF_VALIDATOR": str(module)})
            if result.returncode == 0:
                khronos = json.loads(result.stdout)
            else:
                reason = f"it failed: {result.stderr.strip()[:200]}"
        except (subprocess.TimeoutExpired, ValueError, OSError) as error:
            reason = f"it failed: {error}"
    issues = report["issues"]
    if khronos is None:
        issues["messages"].append({"code": "KHRONOS_UNAVAILABLE", "message": f"The Khronos glTF-Validator was not run: {reason}.",
                                   "severity": 2, "pointer": ""})
    else:
        report["khronos"] = {"validatorVersion": khronos.get("validatorVersion"), "info": khronos.get("info")}
        for message in khronos["issues"]["messages"]:
            issues["messages"].append({**message, "code": f"KHRONOS_{message['code']}"})
    for key, severity in (("numErrors", 0), ("numWarnings", 1), ("numInfos", 2), ("numHints", 3)):
        issues[key] = sum(1 for m in issues["messages"] if m["severity"] == severity)
    return report
