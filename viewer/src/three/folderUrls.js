// Resolving a glTF file's relative URIs inside its folder (SCML: paths outside an asset's folder are refused). No
// three.js here: the page's early fetches use it before three.js has loaded.

/**
 * Resolve a relative URI against a folder URL, refusing schemes, absolute paths and paths that climb out of it.
 *
 * @param {string} uri the relative URI of a resource
 * @param {string} folder the folder (URL ending in '/') of the glTF file
 * @returns {string} the absolute URL
 */
export function resolveInsideFolder(uri, folder) {
	if (/^[a-z][a-z0-9+.-]*:/i.test(uri) || uri.startsWith('/') || uri.startsWith('\\')) {
		throw new Error(`URI ${uri} is not relative to the file's folder; it is not fetched`);
	}
	const base = new URL(folder, globalThis.location?.href ?? 'http://localhost/');
	const resolved = new URL(uri, base);
	const decoded = decodeURIComponent(resolved.pathname);
	if (resolved.origin !== base.origin || !decoded.startsWith(decodeURIComponent(base.pathname)) || decodeURIComponent(uri).split(/[\\/]/).includes('..')) {
		throw new Error(`URI ${uri} resolves outside the file's folder; it is not read`);
	}
	return resolved.href;
}
