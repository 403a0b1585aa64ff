// Volume ray marching: DVR, MIP, MinIP, average and isosurface, with Phong shading from five
// gradient operators. Mirrors plugins/rendering/src/raycast.rs (the CPU reference) step for step:
// change one, change the other, and the GPU-vs-CPU tests hold them together.
//
// Drawn as a fullscreen triangle per volume and view, after the opaque pass: each ray stops at
// the depth of the meshes already drawn and writes the depth of what it shows.

struct RayMarch {
    clip_from_world: mat4x4<f32>,
    world_from_clip: mat4x4<f32>,
    tex_from_world: mat4x4<f32>,
    // Gradient in voxel units to a world direction.
    gradient_to_world: mat3x3<f32>,
    iso_color: vec3<f32>,
    step: f32,
    size: vec3<f32>,
    opacity_exponent: f32,
    bricks: vec3<f32>,
    iso: f32,
    window: vec2<f32>,
    viewport_origin: vec2<f32>,
    viewport_size: vec2<f32>,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    flags: u32,
    clip_count: u32,
    crop_lo: vec3<f32>,
    crop_hi: vec3<f32>,
    // Texture-space planes: t is kept where dot(xyz, t) >= w.
    clip_planes: array<vec4<f32>, 4>,
    // DRR (the volume holds attenuation, 1/mm): unused, gamma, attenuation at intensities 0 and 1.
    drr: vec4<f32>,
    // Voxels an empty-space-skipping brick spans along each axis.
    brick: vec3<f32>,
    // The volume texture holds the file's own 8- or 16-bit values where it can: raw texel value
    // to normalised intensity, scale and offset.
    texel_map: vec2<f32>,
}

const MODE_DVR: u32 = 0u;
const MODE_MIP: u32 = 1u;
const MODE_MINIP: u32 = 2u;
const MODE_AVERAGE: u32 = 3u;
const MODE_ISO: u32 = 4u;
const MODE_DRR: u32 = 5u;

const GRADIENT_INTERMEDIATE: u32 = 0u;
const GRADIENT_CENTRAL: u32 = 1u;
const GRADIENT_SOBEL: u32 = 2u;
const GRADIENT_NEUMANN: u32 = 3u;

// Each pipeline is specialised (plugin.rs) to one mode, gradient operator and shading choice, so
// it carries only its own code.
const RAY_MODE: u32 = #{RAY_MODE}u;
const GRADIENT_OP: u32 = #{GRADIENT_OP}u;
const RAY_FLAGS: u32 = #{RAY_FLAGS}u;

const FLAG_SHADING: u32 = 1u;
const FLAG_PRECOMPUTED: u32 = 2u;
const FLAG_SKIP_EMPTY: u32 = 4u;
const FLAG_JITTER: u32 = 8u;
const FLAG_DRR_RAW: u32 = 16u;
const FLAG_COLOUR: u32 = 32u;

const TABLE_SIZE: f32 = 1024.0;
const ISO_BISECTIONS: u32 = 6u;
const PROJECTION_SEED_STRIDE: u32 = 16u;
const PROJECTION_RUN: u32 = 2u;
const OPAQUE: f32 = 0.99;
const DEPTH_OPACITY: f32 = 0.5;
const GRADIENT_EPSILON: f32 = 1e-5;
const MIN_DIRECTION: f32 = 1e-12;

@group(0) @binding(0) var<uniform> u: RayMarch;
@group(0) @binding(1) var volume_texture: texture_3d<f32>;
@group(0) @binding(2) var linear_sampler: sampler;
@group(0) @binding(3) var table_texture: texture_2d<f32>;
@group(0) @binding(4) var occupancy_texture: texture_3d<u32>;
@group(0) @binding(5) var gradient_texture: texture_3d<f32>;
@group(0) @binding(6) var scene_depth: texture_depth_2d;
// A colour volume's own RGBA (sRGB, decoded by the sampler); 1x1x1 for other volumes.
@group(0) @binding(7) var colour_texture: texture_3d<f32>;

struct FragmentOutput {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
}

fn jitter(x: u32, y: u32) -> f32 {
    let state = (x * 1973u + y * 9277u) * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    let hash = (word >> 22u) ^ word;
    return f32(hash >> 8u) / 16777216.0;
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        return c / 12.92;
    }
    return pow((c + 0.055) / 1.055, 2.4);
}

fn slab(origin: vec3<f32>, dir: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec2<f32> {
    let inv = vec3(1.0) / dir;
    let a = (lo - origin) * inv;
    let b = (hi - origin) * inv;
    let near = min(a, b);
    let far = max(a, b);
    return vec2(max(max(near.x, near.y), near.z), min(min(far.x, far.y), far.z));
}

fn safe_component(c: f32) -> f32 {
    if abs(c) < MIN_DIRECTION {
        return select(MIN_DIRECTION, -MIN_DIRECTION, c < 0.0);
    }
    return c;
}

fn unproject(ndc: vec2<f32>, z: f32) -> vec3<f32> {
    let p = u.world_from_clip * vec4(ndc, z, 1.0);
    return p.xyz / p.w;
}

fn depth_of(world: vec3<f32>) -> f32 {
    let clip = u.clip_from_world * vec4(world, 1.0);
    return clip.z / clip.w;
}

fn intensity(raw: f32) -> f32 {
    return raw * u.texel_map.x + u.texel_map.y;
}

fn sample_volume(p: vec3<f32>) -> f32 {
    return intensity(textureSampleLevel(volume_texture, linear_sampler, p, 0.0).r);
}

// The voxels' own colour where the volume has it, else `fallback`.
fn voxel_colour(p: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    if (RAY_FLAGS & FLAG_COLOUR) != 0u {
        return textureSampleLevel(colour_texture, linear_sampler, p, 0.0).rgb;
    }
    return fallback;
}

fn at_offset(p: vec3<f32>, texel: vec3<f32>, a: i32, b: i32, c: i32) -> f32 {
    return sample_volume(p + vec3(f32(a), f32(b), f32(c)) * texel);
}

// Eqs. 8-12 of the gradients paper, in voxel units (see plugins/rendering/src/gradient.rs).
fn gradient_at(p: vec3<f32>) -> vec3<f32> {
    if (RAY_FLAGS & FLAG_PRECOMPUTED) != 0u {
        return textureSampleLevel(gradient_texture, linear_sampler, p, 0.0).xyz;
    }
    let texel = vec3(1.0) / u.size;
    if GRADIENT_OP == GRADIENT_INTERMEDIATE {
        let c = sample_volume(p);
        return vec3(at_offset(p, texel, 1, 0, 0) - c, at_offset(p, texel, 0, 1, 0) - c, at_offset(p, texel, 0, 0, 1) - c);
    }
    if GRADIENT_OP == GRADIENT_CENTRAL {
        return vec3(
            at_offset(p, texel, 1, 0, 0) - at_offset(p, texel, -1, 0, 0),
            at_offset(p, texel, 0, 1, 0) - at_offset(p, texel, 0, -1, 0),
            at_offset(p, texel, 0, 0, 1) - at_offset(p, texel, 0, 0, -1),
        ) * 0.5;
    }
    var corner = 1.0;
    var edge = 3.0;
    var face = 6.0;
    if GRADIENT_OP == GRADIENT_NEUMANN {
        corner = 2.0;
    } else if GRADIENT_OP != GRADIENT_SOBEL {
        // Zucker-Hummel: the inverse distance of each neighbour.
        corner = 1.0 / sqrt(3.0);
        edge = 1.0 / sqrt(2.0);
        face = 1.0;
    }
    let w = array<f32, 9>(corner, edge, corner, edge, face, edge, corner, edge, corner);
    var s: array<f32, 27>;
    for (var n = 0; n < 27; n++) {
        if n != 13 {
            s[n] = at_offset(p, texel, n % 3 - 1, (n / 3) % 3 - 1, n / 9 - 1);
        }
    }
    var g = vec3(0.0);
    var total = 0.0;
    for (var a = 0; a < 3; a++) {
        for (var b = 0; b < 3; b++) {
            let weight = w[a * 3 + b];
            total += weight;
            g.x += weight * (s[2 + 3 * a + 9 * b] - s[3 * a + 9 * b]);
            g.y += weight * (s[a + 6 + 9 * b] - s[a + 9 * b]);
            g.z += weight * (s[a + 3 * b + 18] - s[a + 3 * b]);
        }
    }
    return g / (2.0 * total);
}

fn shade(color: vec3<f32>, p: vec3<f32>, view: vec3<f32>) -> vec3<f32> {
    let g = gradient_at(p);
    if length(g) <= GRADIENT_EPSILON {
        return color;
    }
    let n = normalize(u.gradient_to_world * g);
    let diffuse = abs(dot(n, view));
    let specular = pow(diffuse, u.shininess);
    return color * (u.ambient + u.diffuse * diffuse) + vec3(u.specular * specular);
}

fn grey(value: f32) -> vec4<f32> {
    let g = clamp((value - u.window.x) / (u.window.y - u.window.x), 0.0, 1.0);
    return vec4(vec3(srgb_to_linear(g)), 1.0);
}

fn unit(axis: i32) -> vec3<i32> {
    return vec3<i32>(select(0, 1, axis == 0), select(0, 1, axis == 1), select(0, 1, axis == 2));
}

// Joseph's method on an attenuation volume (1/mm), as medxr_radiotherapy::drr: a sample at each voxel plane of the axis the ray
// runs most along, interpolated bilinearly within the plane from four texel loads (the sampler's
// hardware weights are too coarse on some devices for 1 % agreement), each standing for the
// ray's length across one voxel of that axis. t is in world metres.
fn optical_length(o: vec3<f32>, d: vec3<f32>, t0: f32, t1: f32) -> f32 {
    let n = u.size;
    let per_metre = abs(d * n);
    var a = 0;
    if per_metre.y > per_metre.x && per_metre.y >= per_metre.z {
        a = 1;
    } else if per_metre.z > per_metre.x && per_metre.z > per_metre.y {
        a = 2;
    }
    let b = (a + 1) % 3;
    let c = (a + 2) % 3;
    let e0 = (o[a] + d[a] * t0) * n[a] - 0.5;
    let e1 = (o[a] + d[a] * t1) * n[a] - 0.5;
    let first = ceil(min(e0, e1));
    let last = floor(max(e0, e1));
    // Upper neighbours within the grid (none along an axis of one voxel).
    let step_b = select(1, 0, n[b] < 2.0);
    let step_c = select(1, 0, n[c] < 2.0);
    var sum = 0.0;
    for (var k = first; k <= last; k += 1.0) {
        let t = ((k + 0.5) / n[a] - o[a]) / d[a];
        let p = (o + d * t) * n - 0.5;
        let x = clamp(p[b], 0.0, n[b] - 1.0);
        let y = clamp(p[c], 0.0, n[c] - 1.0);
        let i = min(floor(x), max(n[b] - 2.0, 0.0));
        let j = min(floor(y), max(n[c] - 2.0, 0.0));
        let at = unit(a) * i32(k) + unit(b) * i32(i) + unit(c) * i32(j);
        let along_b = unit(b) * step_b;
        let along_c = unit(c) * step_c;
        let v00 = intensity(textureLoad(volume_texture, at, 0).r);
        let v10 = intensity(textureLoad(volume_texture, at + along_b, 0).r);
        let v01 = intensity(textureLoad(volume_texture, at + along_c, 0).r);
        let v11 = intensity(textureLoad(volume_texture, at + along_b + along_c, 0).r);
        let near = mix(v00, v10, x - i);
        let far = mix(v01, v11, x - i);
        let value = mix(near, far, y - j);
        sum += mix(u.drr.z, u.drr.w, value);
    }
    // Metres of ray per plane, in mm.
    return sum * 1000.0 / per_metre[a];
}

@fragment
fn fragment(@builtin(position) frag: vec4<f32>) -> FragmentOutput {
    let pixel = frag.xy - u.viewport_origin;
    let ndc = vec2(pixel.x / u.viewport_size.x * 2.0 - 1.0, 1.0 - pixel.y / u.viewport_size.y * 2.0);
    let origin = unproject(ndc, 1.0);
    // A DRR's ray is measured against the volume's faces to a fraction of a plane: take its
    // direction over a long baseline (a hundred near distances under reverse-Z perspective).
    let toward = select(0.5, 0.01, RAY_MODE == MODE_DRR);
    let dir = normalize(unproject(ndc, toward) - origin);
    let o = (u.tex_from_world * vec4(origin, 1.0)).xyz;
    let d_raw = (u.tex_from_world * vec4(dir, 0.0)).xyz;
    let d = vec3(safe_component(d_raw.x), safe_component(d_raw.y), safe_component(d_raw.z));
    let span = slab(o, d, u.crop_lo, u.crop_hi);
    var t0 = max(span.x, 0.0);
    var t_end = span.y;
    for (var c = 0u; c < u.clip_count; c++) {
        let plane = u.clip_planes[c];
        let along = dot(plane.xyz, d);
        let at = dot(plane.xyz, o);
        if along > 0.0 {
            t0 = max(t0, (plane.w - at) / along);
        } else if along < 0.0 {
            t_end = min(t_end, (plane.w - at) / along);
        } else if at < plane.w {
            t_end = t0;
        }
    }
    let scene = textureLoad(scene_depth, vec2<i32>(frag.xy), 0);
    if scene > 0.0 {
        t_end = min(t_end, dot(unproject(ndc, scene) - origin, dir));
    }
    if t_end <= t0 {
        discard;
        return FragmentOutput(vec4(0.0), 0.0);
    }
    if RAY_MODE == MODE_DRR {
        let length = optical_length(o, d, t0, t_end);
        if (u.flags & FLAG_DRR_RAW) != 0u {
            let bits = bitcast<u32>(length);
            let bytes = vec4(f32(bits & 255u), f32((bits >> 8u) & 255u), f32((bits >> 16u) & 255u), f32(bits >> 24u));
            return FragmentOutput(bytes / 255.0, 0.0);
        }
        let intensity = pow(clamp(1.0 - exp(-length), 0.0, 1.0), 1.0 / u.drr.y);
        return FragmentOutput(vec4(vec3(srgb_to_linear(intensity)), 1.0), 0.0);
    }
    var offset = 0.0;
    if (u.flags & FLAG_JITTER) != 0u {
        offset = jitter(u32(pixel.x), u32(pixel.y));
    }
    let n = u.size;

    var color = vec3(0.0);
    var alpha = 0.0;
    var depth_t = -1.0;
    var extreme = select(0.0, 1.0, RAY_MODE == MODE_MINIP);
    var sum = 0.0;
    var count = 0u;
    // MIP and MinIP skip bricks that cannot beat `limit`, the extreme of the samples seen so far.
    // Seeding it with every PROJECTION_SEED_STRIDE-th sample (a subset of the ray's own samples,
    // so the image and its depth stay exactly those of the full march) lets rays skip from their
    // entry instead of only behind what they have already passed.
    let bounded = (u.flags & FLAG_SKIP_EMPTY) != 0u && (RAY_MODE == MODE_MIP || RAY_MODE == MODE_MINIP);
    var limit = extreme;
    if bounded {
        limit = sample_volume(o + d * (t0 + offset * u.step));
        for (var j = PROJECTION_SEED_STRIDE; ; j += PROJECTION_SEED_STRIDE) {
            let t = t0 + (f32(j) + offset) * u.step;
            if t >= t_end {
                break;
            }
            let value = sample_volume(o + d * t);
            limit = select(min(limit, value), max(limit, value), RAY_MODE == MODE_MIP);
        }
    }
    var i = 0u;
    loop {
        let t = t0 + (f32(i) + offset) * u.step;
        if t >= t_end {
            break;
        }
        let pos = o + d * t;
        if (u.flags & FLAG_SKIP_EMPTY) != 0u {
            let v = clamp(pos * n - 0.5, vec3(0.0), n - 1.0);
            let b = min(floor(v / u.brick), u.bricks - 1.0);
            let level = textureLoad(occupancy_texture, vec3<i32>(b), 0).r;
            var skip = level == 0u;
            if RAY_MODE == MODE_MIP {
                skip = f32(level) / 65535.0 < limit;
            } else if RAY_MODE == MODE_MINIP {
                skip = f32(level) / 65535.0 > limit;
            } else if RAY_MODE == MODE_AVERAGE {
                skip = false;
            }
            if skip {
                // Exit of this brick (the outer bricks reach the box faces), in whole steps.
                let lo = select((b * u.brick + 0.5) / n, vec3(0.0), b == vec3(0.0));
                let hi = select(((b + 1.0) * u.brick + 0.5) / n, vec3(1.0), b == u.bricks - 1.0);
                let brick_exit = slab(o, d, lo, hi).y;
                let next = ceil((brick_exit - t0) / u.step - offset);
                i = max(i + 1u, u32(max(next, 0.0)));
                continue;
            }
        }
        if RAY_MODE == MODE_MIP || RAY_MODE == MODE_MINIP {
            // A run of samples per brick test: sampling more than skipping would is harmless
            // here, as only samples beyond `limit` change the result.
            for (var k = 0u; k < PROJECTION_RUN; k++) {
                let tk = t0 + (f32(i + k) + offset) * u.step;
                let value = sample_volume(o + d * tk);
                let beats = select((value < extreme), (value > extreme), RAY_MODE == MODE_MIP);
                if tk < t_end && (beats || depth_t < 0.0) {
                    extreme = value;
                    depth_t = tk;
                    limit = select(min(limit, value), max(limit, value), RAY_MODE == MODE_MIP);
                }
            }
            i += PROJECTION_RUN;
            continue;
        }
        let value = sample_volume(pos);
        if RAY_MODE == MODE_DVR {
            let entry = textureSampleLevel(table_texture, linear_sampler, vec2(value, 0.5), 0.0);
            if entry.w > 0.0 {
                let a = 1.0 - pow(1.0 - entry.w, u.opacity_exponent);
                var c = voxel_colour(pos, entry.xyz);
                if (RAY_FLAGS & FLAG_SHADING) != 0u {
                    c = shade(c, pos, -dir);
                }
                color += (1.0 - alpha) * a * c;
                alpha += (1.0 - alpha) * a;
                if depth_t < 0.0 && alpha >= DEPTH_OPACITY {
                    depth_t = t;
                }
                if alpha >= OPAQUE {
                    break;
                }
            }
        } else if RAY_MODE == MODE_AVERAGE {
            sum += value;
            count += 1u;
        } else if value >= u.iso {
            var lo = max(t - u.step, t0);
            var hi = t;
            for (var k = 0u; k < ISO_BISECTIONS; k++) {
                let mid = 0.5 * (lo + hi);
                if sample_volume(o + d * mid) >= u.iso {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            var c = voxel_colour(o + d * hi, u.iso_color);
            if (RAY_FLAGS & FLAG_SHADING) != 0u {
                c = shade(c, o + d * hi, -dir);
            }
            return FragmentOutput(vec4(c, 1.0), depth_of(origin + dir * hi));
        }
        i += 1u;
    }
    if RAY_MODE == MODE_DVR && alpha > 0.0 {
        var depth = scene;
        if depth_t >= 0.0 {
            depth = depth_of(origin + dir * depth_t);
        }
        return FragmentOutput(vec4(color, alpha), depth);
    }
    if (RAY_MODE == MODE_MIP || RAY_MODE == MODE_MINIP) && depth_t >= 0.0 {
        return FragmentOutput(grey(extreme), depth_of(origin + dir * depth_t));
    }
    if RAY_MODE == MODE_AVERAGE && count > 0u {
        return FragmentOutput(grey(sum / f32(count)), depth_of(origin + dir * t0));
    }
    discard;
    return FragmentOutput(vec4(0.0), 0.0);
}
