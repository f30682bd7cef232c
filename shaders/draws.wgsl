// Raw draws for the parity tests: for each counter, the Philox block and its four normals.
// Composed after rng.wgsl.

struct DrawParams {
    key: vec2<u32>,
    count: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> draw_params: DrawParams;
@group(0) @binding(1) var<storage, read> counters: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> words: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read_write> gaussians: array<vec4<f32>>;

@compute @workgroup_size(64)
fn draws_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= draw_params.count {
        return;
    }
    words[i] = philox4x32_10(counters[i], draw_params.key);
    gaussians[i] = normals4(counters[i], draw_params.key);
}
