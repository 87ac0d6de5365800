// Weight loader for ggml q8_0 storage (docs/kernels.md): a row of K values is
// nb = ceil(K / 32) blocks, stored as nb * 8 words of i8 quants (value k in byte k % 4 of
// word k / 4), then ceil(nb / 2) words of f16 scales (block b in word b / 2, low half for
// even b), so `stride` = 8 nb + ceil(nb / 2), padded by at most 3 words (texture rows,
// src/kernels/matrix.rs), and nb = floor(2 stride / 17) either way. A value is q * d.
// Composed in front of a kernel that reads weights through w1 / w4 / w8 / w_block_dot
// (`WEIGHT_VARIANTS` in src/gpu/shaders.rs; such a kernel declares the binding `w` at
// slot 1, which the word source composed in front binds: words_buffer.wgsl or
// words_texture.wgsl).

// The f16 scale of the block holding value k of the row starting at word `base`.
fn q8_scale(base: u32, stride: u32, k: u32) -> f32 {
    let blocks = (2u * stride) / 17u;
    let pair = unpack2x16float(w_word(base + 8u * blocks + k / 64u));
    return select(pair.x, pair.y, ((k >> 5u) & 1u) == 1u);
}

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    let base = row * stride;
    // Byte k % 4 moved to the top, then sign-extended back down (no extractBits: MSL 1.x
    // lacks it).
    let q = (bitcast<i32>(w_word(base + k / 4u)) << (24u - 8u * (k & 3u))) >> 24u;
    return f32(q) * q8_scale(base, stride, k);
}

// Four consecutive values starting at k, a multiple of 4 (so inside one block and one word).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let base = row * stride;
    let q = bitcast<i32>(w_word(base + k / 4u));
    let v = vec4<i32>(q << 24u, q << 16u, q << 8u, q) >> vec4<u32>(24u);
    return vec4<f32>(v) * q8_scale(base, stride, k);
}

// Eight consecutive values starting at k, a multiple of 8 (so inside one block, in two
// words at an even offset: one texel in textures), with the block's scale loaded once.
fn w8(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 2> {
    let base = row * stride;
    let d = q8_scale(base, stride, k);
    let q = bitcast<vec2<i32>>(w_words2(base + k / 4u));
    let lo = vec4<i32>(q.x << 24u, q.x << 16u, q.x << 8u, q.x) >> vec4<u32>(24u);
    let hi = vec4<i32>(q.y << 24u, q.y << 16u, q.y << 8u, q.y) >> vec4<u32>(24u);
    return array<vec4<f32>, 2>(vec4<f32>(lo) * d, vec4<f32>(hi) * d);
}

// The dot product of the 32 values k .. k + 31 of a row (k a multiple of 32: one block) with
// `a`, 8 groups of 4 in the same order; the scale multiplies the block's sum once instead of
// every value.
fn w_block_dot(row: u32, stride: u32, k: u32, a: array<vec4<f32>, 8>) -> f32 {
    let base = row * stride;
    var sum = 0.0;
    // The block's 8 quant words, 4 at a time (k / 4 is a multiple of 8).
    for (var h = 0u; h < 2u; h++) {
        let words = bitcast<vec4<i32>>(w_words4(base + k / 4u + 4u * h));
        for (var j = 0u; j < 4u; j++) {
            let q = words[j];
            let v = vec4<i32>(q << 24u, q << 16u, q << 8u, q) >> vec4<u32>(24u);
            sum += dot(a[4u * h + j], vec4<f32>(v));
        }
    }
    return sum * q8_scale(base, stride, k);
}
