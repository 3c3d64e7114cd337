/**
 * The `scml-js` command: a thin layer over the decoder core.
 *
 *     scml-js relight FILE --light=X,Y,Z [--model ID] [--view N] [--band N] [--bits 16|8]
 *                          [--level L] [--region X,Y,W,H] [--display] -o OUT.png
 *     scml-js info FILE [--json]
 *
 * `relight` writes the selected model's output at the light, clamped to [0, 1], in the model's
 * own signal space (what the conformance suite compares), as a PNG of 16 (default) or 8 bits
 * with texel = round(value · (2^bits − 1)); `--display` applies the sRGB OETF to linear models
 * first. One channel for a one-channel band, RGB otherwise. The PNG is written to a temporary
 * file and renamed, so a failed run leaves no partial output.
 *
 * Exit status: 0 success, 1 a file or value the decoder cannot use (one-line message on
 * stderr), 2 a usage error.
 *
 * @module cli
 */

import { rename, unlink, writeFile } from 'node:fs/promises';
import path from 'node:path';
import { parseArgs } from 'node:util';
import pngjs from 'pngjs';
import { ScmlError } from './core/errors.js';
import { srgbEncode } from './core/basis.js';
import { listViewModels, selectModel } from './core/describe.js';
import { relightView } from './core/evaluate.js';
import { openAssetFile } from './core/node-files.js';

const USAGE = `usage: scml-js relight FILE --light=X,Y,Z [--model ID] [--view N] [--band N] [--bits 16|8]
                       [--level L] [--region X,Y,W,H] [--display] -o OUT.png
       scml-js info FILE [--json]

relight  evaluate the model SCML-COMPAT-4 selects (or --model ID) of view N (default 0) at the
         light direction X,Y,Z (view frame, Z > 0; normalised), tiles assembled, clamped to
         [0, 1], in the model's signal space (--display: sRGB-encode linear models), and write
         a PNG (16 bits per channel unless --bits 8); for a pyramid view, level L (DeepZoom
         numbering, default the full view) and the region of X,Y,W,H level pixels (default the
         whole level; the output is W × H), read from the tiles the region meets
info     print the file's version, bands, views, models (with why a model is not supported),
         maps and the model each view shows`;

class UsageError extends Error {}

/**
 * Run the command.
 *
 * @param {string[]} argv arguments after the program name
 * @param {{stdout?: NodeJS.WritableStream, stderr?: NodeJS.WritableStream}} [streams]
 * @returns {Promise<number>} the exit status
 */
export async function main(argv, streams = {}) {
  const stdout = streams.stdout || process.stdout;
  const stderr = streams.stderr || process.stderr;
  try {
    const [command, ...rest] = argv;
    if (command === 'relight') return await relightCommand(rest, stdout, stderr);
    if (command === 'info') return await infoCommand(rest, stdout);
    if (command === '--help' || command === '-h' || command === 'help') {
      stdout.write(`${USAGE}\n`);
      return 0;
    }
    throw new UsageError(command === undefined ? 'give a command: relight or info' : `unknown command "${command}"`);
  } catch (error) {
    if (error instanceof UsageError || (error && error.code && String(error.code).startsWith('ERR_PARSE_ARGS'))) {
      stderr.write(`scml-js: ${error.message.split('\n')[0]}\n${USAGE}\n`);
      return 2;
    }
    if (error instanceof ScmlError) {
      stderr.write(`scml-js: ${error.message}\n`);
      return 1;
    }
    const message = error && error.message ? error.message.split('\n')[0] : String(error);
    stderr.write(`scml-js: cannot process the file: ${message}\n`);
    return 1;
  }
}

function parseIndex(value, name) {
  if (value === undefined) return undefined;
  if (!/^\d+$/.test(value)) throw new UsageError(`--${name} must be a non-negative integer, got "${value}"`);
  return Number(value);
}

function parseLight(text) {
  if (text === undefined) throw new UsageError('relight needs --light=X,Y,Z');
  const parts = text.split(',');
  const values = parts.map((part) => Number(part.trim()));
  if (parts.length !== 3 || parts.some((part) => part.trim() === '') || !values.every(Number.isFinite)) {
    throw new UsageError(`--light must be three numbers X,Y,Z, got "${text}"`);
  }
  return values;
}

function parseRegion(text) {
  if (text === undefined) return undefined;
  const parts = text.split(',');
  if (parts.length !== 4 || !parts.every((part) => /^\d+$/.test(part.trim()))) {
    throw new UsageError(`--region must be four non-negative integers X,Y,W,H, got "${text}"`);
  }
  const [x, y, width, height] = parts.map(Number);
  if (width === 0 || height === 0) throw new UsageError(`--region needs a positive width and height, got "${text}"`);
  return { x, y, width, height };
}

async function relightCommand(args, stdout, stderr) {
  const { values, positionals } = parseArgs({
    args,
    allowPositionals: true,
    options: {
      light: { type: 'string' },
      model: { type: 'string' },
      view: { type: 'string' },
      band: { type: 'string' },
      bits: { type: 'string', default: '16' },
      display: { type: 'boolean', default: false },
      output: { type: 'string', short: 'o' },
      quiet: { type: 'boolean', short: 'q', default: false },
      level: { type: 'string' },
      region: { type: 'string' },
    },
  });
  if (positionals.length !== 1) throw new UsageError('relight takes one FILE');
  if (!values.output) throw new UsageError('relight needs -o OUT.png');
  if (values.bits !== '16' && values.bits !== '8') throw new UsageError(`--bits must be 16 or 8, got "${values.bits}"`);
  const light = parseLight(values.light);
  const asset = await openAssetFile(positionals[0]);
  // A progress line on an interactive terminal only: pipes and the conformance runner see none.
  const showProgress = !values.quiet && stderr.isTTY;
  const result = await relightView(asset, {
    onProgress: showProgress ? (done, total) => stderr.write(`\rscml-js: decoded ${done}/${total} images${done === total ? '\n' : ''}`) : undefined,
    light,
    view: parseIndex(values.view, 'view'),
    band: parseIndex(values.band, 'band'),
    model: values.model,
    level: parseIndex(values.level, 'level'),
    region: parseRegion(values.region),
  });
  const bits = Number(values.bits);
  const max = bits === 16 ? 65535 : 255;
  const encode = values.display && result.signal === 'linear' ? srgbEncode : (v) => v;
  const texels = bits === 16 ? new Uint16Array(result.data.length) : new Uint8Array(result.data.length);
  for (let i = 0; i < texels.length; i += 1) texels[i] = Math.round(encode(result.data[i]) * max);
  const colorType = result.channels === 1 ? 0 : 2;
  // pngjs deflates with Node's zlib; the Sub filter alone is 2× faster than adaptive filtering
  // and within 3 % of its size on relit images.
  const png = pngjs.PNG.sync.write(
    { width: result.width, height: result.height, data: Buffer.from(texels.buffer, texels.byteOffset, texels.byteLength) },
    { colorType, inputColorType: colorType, inputHasAlpha: false, bitDepth: bits, filterType: 1, deflateLevel: 6 },
  );
  await writeAtomically(values.output, png);
  if (!values.quiet && stdout.isTTY) {
    const what = result.kind === 'model' ? `model "${result.id}" (${result.type}, ${result.signal})` : 'the fallback material';
    stdout.write(`wrote ${values.output}: ${result.width} × ${result.height}, ${what}\n`);
  }
  return 0;
}

async function writeAtomically(target, bytes) {
  const temporary = path.join(path.dirname(path.resolve(target)), `.${path.basename(target)}.${process.pid}.tmp`);
  try {
    await writeFile(temporary, bytes);
    await rename(temporary, target);
  } catch (error) {
    await unlink(temporary).catch(() => {});
    throw new ScmlError(`cannot write ${target}: ${error.message}`);
  }
}

async function infoCommand(args, stdout) {
  const { values, positionals } = parseArgs({ args, allowPositionals: true, options: { json: { type: 'boolean', default: false } } });
  if (positionals.length !== 1) throw new UsageError('info takes one FILE');
  const asset = await openAssetFile(positionals[0]);
  const summary = summarise(asset);
  stdout.write(values.json ? `${JSON.stringify(summary, null, 2)}\n` : formatSummary(summary));
  return 0;
}

function summarise(asset) {
  const { description } = asset;
  return {
    file: asset.file,
    container: asset.container,
    version: description.version,
    bands: description.bands.map(({ index, name, channels }) => ({ index, name, channels })),
    views: description.views.map((view) => {
      const first = description.materials[view.tiles[0].material];
      const choice = selectModel(description, { view: view.index });
      return {
        index: view.index,
        name: view.name,
        side: view.side,
        width: view.width,
        height: view.height,
        tiles: view.tiled ? view.tiles.length : 0,
        shows: choice.kind === 'model' ? choice.id : `fallback (${choice.reason})`,
        models: listViewModels(description, view.index).map((entry) => {
          const model = first.models.find((m) => m.id === entry.id);
          return {
            id: entry.id,
            type: entry.type,
            band: entry.band,
            signal: model.signal,
            colorModel: model.colorModel,
            order: model.order,
            components: model.components,
            coefficients: model.coefficientCount,
            planes: model.planes.length,
            supported: entry.supported,
            reason: entry.reason,
          };
        }),
        maps: first.maps.map(({ semantic, method, band, bitDepth }) => ({ semantic, method, band, bitDepth })),
      };
    }),
    viewer: description.viewer,
  };
}

function formatSummary(summary) {
  const lines = [
    `${summary.file} (${summary.container}), EXT_scml ${summary.version}`,
    `bands: ${summary.bands.map((b) => `${b.index} ${b.name} (${b.channels} ch)`).join(', ')}`,
  ];
  for (const view of summary.views) {
    lines.push(`view ${view.index}${view.name ? ` "${view.name}"` : ''}: ${view.side}, ${view.width} × ${view.height}`
      + `${view.tiles ? `, ${view.tiles} tiles` : ''}; shows ${view.shows}`);
    for (const model of view.models) {
      const detail = [model.type, model.colorModel, model.order !== null ? `order ${model.order}` : null,
        model.components ? `components ${model.components.join('/')}` : null, model.signal, `band ${model.band}`,
        `${model.coefficients} coefficients in ${model.planes} planes`].filter(Boolean).join(', ');
      lines.push(`  model ${model.id}: ${detail}${model.supported ? '' : ` -- not supported: ${model.reason}`}`);
    }
    for (const map of view.maps) lines.push(`  map ${map.semantic} (${map.method}, band ${map.band}, ${map.bitDepth}-bit)`);
  }
  if (summary.viewer) lines.push(`viewer settings: ${JSON.stringify(summary.viewer)}`);
  return `${lines.join('\n')}\n`;
}
