// The chunk shader: packed per-vertex AO, interpolated bilinearly over each quad.
//
// Every vertex of a quad carries the quad's packed AO byte (bits 2i..2i+1 = AO level of corner i,
// corners at quad-local (u, v) = (0,0), (1,0), (1,1), (0,1)). The vertex shader passes the byte as a
// flat varying and the quad-local uv as a smooth one; the fragment shader extracts the 4 levels,
// maps each through the brightness curve and mixes them bilinearly with the uv as weights. The result
// depends only on the fragment's position in the quad, never on the triangle it is in: no diagonal
// artefact, whatever split the index buffer uses.
//
//   compact layout:  in uvec2 position = (w0, w1); x,y,z,face from w0; block, AO byte, u, v from w1.
//   standard layout: in vec3 position; in vec4 uv = float16 (u, v, block, AO byte as a value):
//                    uint b = uint(round(uv.w)) -- the seed devlog's half -> int cast.
//
// Colours are, with textures on (the default), the texel of the face's tile from /v1/textures.png
// (uploaded as a 2D texture array, one layer per tile: nearest magnification, mipmaps per layer,
// REPEAT wrapping so a greedy quad's uv 0..su repeats the tile once per cell with continuous
// derivatives), or with textures off the block colour from /v1/blocks; all sRGB bytes, multiplied by a
// per-face light and the AO brightness, then mixed with the fog (sky) colour by distance, all in sRGB
// values (no linearisation; the canvas shows exactly these values). The tile of (block, face) comes
// from a 256 x 6 lookup texture (docs/textures.md). See docs/viewer.md.

// Brightness of AO levels 0..3 (0 = darkest). Level 3 is fully lit. ao=3 meshes only use levels 1..3.
export const AO_CURVE = [0.35, 0.6, 0.8, 1.0];
// Per-face light (sRGB multiplier) by outward normal: top, bottom, east/west (x), south/north (z).
export const FACE_LIGHT = { top: 1.0, bottom: 0.55, x: 0.7, z: 0.85 };
export const TRANSLUCENT_ALPHA = 0.65;
// Alpha test of the cutout pass (leaves) with textures on.
export const ALPHA_CUTOFF = 0.5;

const VERTEX_COMPACT = /* glsl */ `
precision highp float;
precision highp int;
uniform mat4 modelMatrix;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
// The two packed words of a compact vertex. Named "position" so that three.js's draw-range and
// wireframe code find the vertex count; it is not a vec3.
in uvec2 position;
out vec2 vUv;
out vec3 vView;
out vec3 vWorld;
flat out uint vAo;
flat out uint vBlock;
flat out vec3 vNormal;
flat out uint vFace;
const vec3 NORMALS[6] = vec3[6](vec3(1, 0, 0), vec3(-1, 0, 0), vec3(0, 1, 0), vec3(0, -1, 0), vec3(0, 0, 1), vec3(0, 0, -1));
void main() {
  uint w0 = position.x, w1 = position.y;
  vec3 p = vec3(float(w0 & 63u), float((w0 >> 6u) & 63u), float((w0 >> 12u) & 63u));
  uint face = (w0 >> 18u) & 7u;
  vBlock = w1 & 255u;
  vAo = (w1 >> 8u) & 255u;
  vUv = vec2(float((w1 >> 16u) & 63u), float((w1 >> 22u) & 63u));
  vFace = min(face, 5u);
  vNormal = NORMALS[vFace];
  vec4 world = modelMatrix * vec4(p, 1.0);
  vWorld = world.xyz;
  vec4 mv = modelViewMatrix * vec4(p, 1.0);
  vView = mv.xyz;
  gl_Position = projectionMatrix * mv;
}`;

const VERTEX_STANDARD = /* glsl */ `
precision highp float;
precision highp int;
uniform mat4 modelMatrix;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
in vec3 position;
in vec4 uv;            // float16 x 4: u, v, block id, packed AO byte (as a value)
out vec2 vUv;
out vec3 vView;
out vec3 vWorld;
flat out uint vAo;
flat out uint vBlock;
void main() {
  vUv = uv.xy;
  vBlock = uint(round(uv.z));
  vAo = uint(round(uv.w)) & 255u;   // cast the half back to an int: the byte
  vec4 world = modelMatrix * vec4(position, 1.0);
  vWorld = world.xyz;
  vec4 mv = modelViewMatrix * vec4(position, 1.0);
  vView = mv.xyz;
  gl_Position = projectionMatrix * mv;
}`;

const FRAGMENT = /* glsl */ `
precision highp float;
precision highp int;
uniform sampler2D blockColors;   // 256 x 1 RGBA8, texel i = colour of block id i (sRGB bytes)
uniform highp sampler2DArray tiles;  // 16 x 16 x n RGBA8, layer i = tile i (sRGB bytes, straight alpha)
uniform sampler2D faceTiles;     // 256 x 6 RGBA8, texel (block, face): tile index = r + 256 g (0xFFFF: none)
uniform int textured;            // 1: sample the tiles, 0: flat block colours
uniform float alphaCutoff;
uniform int aoOn;                // 0: AO ignored (every corner lit)
uniform vec4 aoCurve;            // brightness of AO levels 0..3
uniform vec4 faceLight;          // top, bottom, x, z
uniform vec3 fogColor;           // sRGB, = the clear (sky) colour
uniform float fogNear;
uniform float fogFar;
uniform float alpha;
uniform int cutout;              // 1: alpha-tested pass (leaves): a procedural hole pattern is discarded
in vec2 vUv;
in vec3 vView;
in vec3 vWorld;
flat in uint vAo;
flat in uint vBlock;
#ifdef COMPACT
flat in vec3 vNormal;
flat in uint vFace;
#endif
out vec4 fragColor;

float aoLevelBrightness(uint packedAo, uint corner) {
  return aoCurve[int((packedAo >> (2u * corner)) & 3u)];
}

// Bilinear AO over the quad. Greedy quads span several cells and their uv runs 0..su: the weight is
// the position inside the current cell, and the far edge (uv = su) counts as the end of the last cell.
float ambientOcclusion() {
  if (aoOn == 0) return 1.0;
  vec2 cell = max(min(floor(vUv), ceil(vUv) - 1.0), 0.0);
  vec2 w = clamp(vUv - cell, 0.0, 1.0);
  float b0 = aoLevelBrightness(vAo, 0u);   // corner 0 at (0, 0)
  float b1 = aoLevelBrightness(vAo, 1u);   // corner 1 at (1, 0)
  float b2 = aoLevelBrightness(vAo, 2u);   // corner 2 at (1, 1)
  float b3 = aoLevelBrightness(vAo, 3u);   // corner 3 at (0, 1)
  return mix(mix(b0, b1, w.x), mix(b3, b2, w.x), w.y);
}

float hash3(vec3 p) {
  p = fract(p * 0.3183099 + 0.1);
  p *= 17.0;
  return fract(p.x * p.y * p.z * (p.x + p.y + p.z));
}

void main() {
#ifdef COMPACT
  vec3 n = vNormal;
#else
  vec3 n = normalize(cross(dFdx(vWorld), dFdy(vWorld)));   // flat face normal (front faces only)
#endif
  vec3 an = abs(n);
  float light = an.y > max(an.x, an.z) ? (n.y > 0.0 ? faceLight.x : faceLight.y) : (an.x > an.z ? faceLight.z : faceLight.w);
#ifdef COMPACT
  uint face = vFace;
#else
  // the standard layout's face from the derivative normal: 0..5 = +X, -X, +Y, -Y, +Z, -Z
  uint face = an.y > max(an.x, an.z) ? (n.y > 0.0 ? 2u : 3u) : (an.x > an.z ? (n.x > 0.0 ? 0u : 1u) : (n.z > 0.0 ? 4u : 5u));
#endif
  vec4 base = vec4(texelFetch(blockColors, ivec2(int(vBlock), 0), 0).rgb, 1.0);
  float a = alpha;
  bool sampled = false;
  if (textured == 1) {
    vec4 t = texelFetch(faceTiles, ivec2(int(vBlock), int(face)), 0);
    int tile = int(round(t.r * 255.0)) + 256 * int(round(t.g * 255.0));
    if (tile != 0xFFFF) {
      // (s, t) = (u, 1 - v) per cell: REPEAT does the fract in hardware, and the unwrapped uv keeps
      // the derivatives (mip level) continuous across cell edges, so no seam at the wrap
      base = texture(tiles, vec3(vUv.x, 1.0 - vUv.y, float(tile)));
      sampled = true;
      if (cutout == 1 && base.a < alphaCutoff) discard;
      if (cutout == 0 && alpha < 1.0) a = base.a;   // translucent pass: the tile's own alpha
    }
  }
  if (cutout == 1 && !sampled) {
    vec3 cellPos = floor(vWorld - n * 0.5);
    vec2 sub = floor(fract(vUv) * 4.0);
    if (hash3(cellPos * 1.37 + vec3(sub, float(vBlock))) < 0.22) discard;
  }
  vec3 color = base.rgb * light * ambientOcclusion();
  float fog = smoothstep(fogNear, fogFar, length(vView));
  fragColor = vec4(mix(color, fogColor, fog), a);
}`;

/**
 * Materials for every (layout, pass): {compact: [opaque, cutout, translucent], standard: [...]}, and
 * the shared uniforms (changing one changes every material).
 */
export function makeMaterials(THREE, blockColorTexture, sky, tileTexture, faceTileTexture) {
  const shared = {
    blockColors: { value: blockColorTexture },
    tiles: { value: tileTexture },
    faceTiles: { value: faceTileTexture },
    textured: { value: 1 },
    alphaCutoff: { value: ALPHA_CUTOFF },
    aoOn: { value: 1 },
    aoCurve: { value: new THREE.Vector4(...AO_CURVE) },
    faceLight: { value: new THREE.Vector4(FACE_LIGHT.top, FACE_LIGHT.bottom, FACE_LIGHT.x, FACE_LIGHT.z) },
    fogColor: { value: new THREE.Vector3(sky[0] / 255, sky[1] / 255, sky[2] / 255) },
    fogNear: { value: 60 },
    fogFar: { value: 120 },
  };
  const make = (layout, pass) => {
    const uniforms = { ...shared, alpha: { value: pass === 2 ? TRANSLUCENT_ALPHA : 1.0 }, cutout: { value: pass === 1 ? 1 : 0 } };
    const m = new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: layout === "compact" ? VERTEX_COMPACT : VERTEX_STANDARD,
      fragmentShader: FRAGMENT,
      defines: layout === "compact" ? { COMPACT: 1 } : {},
      uniforms,
      side: THREE.FrontSide,
      transparent: pass === 2,
      depthWrite: pass !== 2,
    });
    m.name = `chunk-${layout}-${["opaque", "cutout", "translucent"][pass]}`;
    return m;
  };
  return {
    shared,
    compact: [0, 1, 2].map((p) => make("compact", p)),
    standard: [0, 1, 2].map((p) => make("standard", p)),
  };
}
