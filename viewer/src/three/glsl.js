// GLSL for EXT_scml: one piece per model type and one per style, assembled into a fragment shader per
// (model layout, style). Programs are cached by three.js on their source text, so tiles and views whose models
// have the same layout share one program; only their uniforms (planes, offsets, scales) differ.

/** Styles of the specification's registry (SCML-VIEWER-2), with their parameter defaults. */
export const STYLES = {
	color: { needs: ['model'], parameters: {} },
	shaded: { needs: ['normal'], parameters: {} },
	shadedExaggerated: { needs: ['normal'], parameters: { exaggeration: 2 } },
	sketch: { needs: ['normal'], parameters: { strength: 4 } },
	specularEnhancement: { needs: ['model', 'normal'], parameters: { diffuse: 0.4, specular: 0.7, exponent: 40 } },
	normals: { needs: ['normal'], parameters: {} },
	albedo: { needs: ['albedo'], parameters: {} },
	ambient: { needs: ['ambient'], parameters: {} },
	depth: { needs: ['depth'], parameters: {} },
};

export const VERTEX_SHADER = /* glsl */ `
varying vec2 vUv;
void main() {
	vUv = uv;
	gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}
`;

const COMMON = /* glsl */ `
precision highp float;
varying vec2 vUv;
uniform vec3 lightDirection;
uniform int outputSignal; // 0: display values (sRGB-encoded), 1: the model's own signal space (conformance read-back)

vec3 srgbOetf(vec3 v) {
	v = clamp(v, 0.0, 1.0);
	return mix(12.92 * v, 1.055 * pow(v, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), v));
}
vec3 srgbEotf(vec3 v) {
	v = clamp(v, 0.0, 1.0); // SCML-MAP-10: the offset-and-scaled value is clamped before the EOTF
	return mix(v / 12.92, pow((v + 0.055) / 1.055, vec3(2.4)), step(vec3(0.04045), v));
}
`;

// A map sampled and reconstructed as offset + scale · normalised texel (SCML-QUANT-1 applied to maps).
function mapPiece(name) {
	return /* glsl */ `
uniform sampler2D ${name}Map;
uniform vec3 ${name}Offset;
uniform vec3 ${name}Scale;
uniform int ${name}Channels;
uniform int ${name}Srgb;
vec3 ${name}Value(vec2 uv) {
	vec3 t = texture2D(${name}Map, uv).rgb;
	if (${name}Channels == 1) t = vec3(t.r);
	return ${name}Offset + ${name}Scale * t;
}
`;
}

const NORMAL_PIECE = mapPiece('normal') + /* glsl */ `
vec3 surfaceNormal(vec2 uv) {
	vec3 n = normalValue(uv);
	float len = length(n);
	return len > 0.0 ? n / len : vec3(0.0, 0.0, 1.0);
}
`;

const ALBEDO_PIECE = mapPiece('albedo') + /* glsl */ `
vec3 linearAlbedo(vec2 uv) {
	vec3 v = albedoValue(uv);
	return albedoSrgb == 1 ? srgbEotf(v) : v;
}
`;

// The coefficient vector of one pixel, from the model's planes: a[coefficients[c]] = offset[c] + scale[c] · t_c.
function coefficientPiece(layout) {
	const lines = [];
	layout.planes.forEach((plane, i) => {
		lines.push(`uniform sampler2D plane${i};`);
	});
	const count = layout.planes.length;
	lines.push(`uniform vec3 planeOffset[${count}];`, `uniform vec3 planeScale[${count}];`);
	lines.push(`float a[${Math.max(1, layout.coefficientCount)}];`);
	lines.push('void loadCoefficients(vec2 uv) {', '\tvec3 v;');
	const swizzle = 'rgb';
	layout.planes.forEach((plane, i) => {
		lines.push(`\tv = planeOffset[${i}] + planeScale[${i}] * texture2D(plane${i}, uv).rgb;`);
		plane.coefficients.forEach((index, c) => lines.push(`\ta[${index}] = v.${swizzle[c]};`));
	});
	lines.push('}');
	return lines.join('\n') + '\n';
}

// model(uv): the model's output in its signal space, before clamping; channels of a 1-channel band are replicated.
function modelPiece(layout) {
	const { type, colorModel, channels } = layout;
	const head = `uniform float lightBasis[${Math.max(1, layout.lightBasisLength)}];\n`;
	if (type === 'ptm' && colorModel === 'lrgb') {
		return head + coefficientPiece(layout) + /* glsl */ `
vec3 model(vec2 uv) {
	loadCoefficients(uv);
	float luminance = 0.0;
	for (int k = 0; k < 6; k++) luminance += a[k] * lightBasis[k];
	return vec3(a[6], a[7], a[8]) * luminance;
}
`;
	}
	if (type === 'ptm' || type === 'hsh') {
		const terms = type === 'ptm' ? 6 : (layout.order + 1) ** 2;
		return head + coefficientPiece(layout) + /* glsl */ `
float channelValue(int c) {
	float v = 0.0;
	for (int k = 0; k < ${terms}; k++) v += a[${terms} * c + k] * lightBasis[k];
	return v;
}
vec3 model(vec2 uv) {
	loadCoefficients(uv);
	${channels === 1 ? 'return vec3(channelValue(0));' : 'return vec3(channelValue(0), channelValue(1), channelValue(2));'}
}
`;
	}
	if (type === 'rbf' || type === 'bilinear') {
		// The colour transform of ycc and ycocg is folded into lightBasis on the CPU (lightWeights.js).
		return head + coefficientPiece(layout) + /* glsl */ `
vec3 model(vec2 uv) {
	loadCoefficients(uv);
	vec3 v = vec3(lightBasis[0], lightBasis[1], lightBasis[2]);
	for (int j = 0; j < ${layout.coefficientCount}; j++) v += a[j] * vec3(lightBasis[3 + 3 * j], lightBasis[4 + 3 * j], lightBasis[5 + 3 * j]);
	return v;
}
`;
	}
	if (type === 'lambertian') {
		// The normal and albedo pieces are always included for a Lambertian model (see fragmentShader).
		return /* glsl */ `
vec3 model(vec2 uv) {
	return linearAlbedo(uv) * max(0.0, dot(surfaceNormal(uv), lightDirection));
}
`;
	}
	throw new Error(`no GLSL for model type ${type}`);
}

// The model's clamped output as display values, or in its own signal space when outputSignal is 1.
const MODEL_OUTPUT = (signal) => /* glsl */ `
vec3 modelOutput(vec2 uv) {
	vec3 v = clamp(model(uv), 0.0, 1.0);
	${signal === 'linear' ? 'if (outputSignal == 0) v = srgbOetf(v);' : ''}
	return v;
}
`;

const STYLE_BODIES = {
	color: 'vec3 colour = modelOutput(vUv);',
	shaded: 'vec3 colour = vec3(max(0.0, dot(surfaceNormal(vUv), lightDirection)));',
	shadedExaggerated: /* glsl */ `vec3 n = surfaceNormal(vUv);
	n = normalize(vec3(exaggeration * n.xy, n.z));
	vec3 colour = vec3(max(0.0, dot(n, lightDirection)));`,
	sketch: 'vec3 colour = vec3(1.0 - clamp(strength * (1.0 - surfaceNormal(vUv).z), 0.0, 1.0));',
	specularEnhancement: /* glsl */ `vec3 n = surfaceNormal(vUv);
	vec3 h = normalize(lightDirection + vec3(0.0, 0.0, 1.0));
	vec3 colour = diffuse * modelOutput(vUv) + specular * pow(max(0.0, dot(n, h)), exponent);`,
	normals: 'vec3 colour = 0.5 * (surfaceNormal(vUv) + 1.0);',
	albedo: 'vec3 colour = srgbOetf(linearAlbedo(vUv));',
	ambient: 'vec3 v = ambientValue(vUv); vec3 colour = ambientSrgb == 1 ? v : srgbOetf(v);',
	depth: 'vec3 colour = vec3(clamp((depthValue(vUv).r - depthRange.x) / max(depthRange.y - depthRange.x, 1e-30), 0.0, 1.0));',
};

const STYLE_UNIFORMS = {
	shadedExaggerated: 'uniform float exaggeration;',
	sketch: 'uniform float strength;',
	specularEnhancement: 'uniform float diffuse;\nuniform float specular;\nuniform float exponent;',
	depth: 'uniform vec2 depthRange;',
};

/**
 * The fallback path's output (SCML-COMPAT-7): the core material's base colour, unlit, as display values:
 * OETF(baseColorFactor · EOTF(texel)), the texture's alpha ignored, EOTF(…) = 1 without a texture.
 */
export const FALLBACK_FRAGMENT_SHADER = COMMON + /* glsl */ `
uniform sampler2D baseColorMap;
uniform int hasBaseColorMap;
uniform vec3 baseColorFactor;
void main() {
	vec3 linear = hasBaseColorMap == 1 ? srgbEotf(texture2D(baseColorMap, vUv).rgb) : vec3(1.0);
	gl_FragColor = vec4(srgbOetf(baseColorFactor * linear), 1.0);
}
`;

/**
 * The fragment shader of one model layout (or none) in one style.
 *
 * @param {object|null} layout the model's layout (models.js): type, colorModel, order, channels, signal,
 *   planes [{coefficients}], coefficientCount, lightBasisLength; null for styles that need no model
 * @param {string} style a key of STYLES
 * @returns {string} GLSL ES 3.0 fragment source (three.js adds the version and output declarations)
 */
export function fragmentShader(layout, style) {
	const needs = new Set(STYLES[style].needs);
	if (layout && layout.type === 'lambertian' && needs.has('model')) {
		needs.add('normal');
		needs.add('albedo');
	}
	const parts = [COMMON];
	if (needs.has('normal')) parts.push(NORMAL_PIECE);
	if (needs.has('albedo')) parts.push(ALBEDO_PIECE);
	if (needs.has('ambient')) parts.push(mapPiece('ambient'));
	if (needs.has('depth')) parts.push(mapPiece('depth'));
	if (needs.has('model')) parts.push(modelPiece(layout), MODEL_OUTPUT(layout.signal));
	if (STYLE_UNIFORMS[style]) parts.push(STYLE_UNIFORMS[style]);
	parts.push(`void main() {\n\t${STYLE_BODIES[style]}\n\tgl_FragColor = vec4(colour, 1.0);\n}\n`);
	return parts.join('\n');
}
