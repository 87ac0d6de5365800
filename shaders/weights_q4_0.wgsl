// Weight loader for ggml q4_0 storage (docs/kernels.md): a row of K values is
// nb = ceil(K / 32) blocks, stored as nb * 4 words of quants in ggml's byte order (byte j of
// a block holds value j in its low nibble and value j + 16 in its high nibble), then
// ceil(nb / 2) words of f16 scales (block b in word b / 2, low half for even b), so
// `stride` = 4 nb + ceil(nb / 2), padded by at most 3 words (texture rows,
// src/kernels/matrix.rs), and nb = floor(2 stride / 9) either way. A value is (q - 8) * d.
// Composed in front of a kernel that reads weights through w1 / w4 / w8 / w_block_dot
// (`WEIGHT_VARIANTS` in src/gpu/shaders.rs; such a kernel declares the binding `w` at
// slot 1, which the word source composed in front binds: words_buffer.wgsl or
// words_texture.wgsl).

// The f16 scale of the block holding value k of the row starting at word `base`.
fn q4_scale(base: u32, stride: u32, k: u32) -> f32 {
    let blocks = (2u * stride) / 9u;
    let pair = unpack2x16float(w_word(base + 4u * blocks + k / 64u));
    return select(pair.x, pair.y, ((k >> 5u) & 1u) == 1u);
}

// The word holding value k's nibble, shifted so that it sits in bits 0..3 (values k + 1,
// k + 2, k + 3 of the same 4-value group follow in bits 8, 16, 24).
fn q4_word(base: u32, k: u32) -> u32 {
    let word = w_word(base + (k >> 5u) * 4u + ((k & 15u) >> 2u));
    return word >> (((k >> 4u) & 1u) * 4u);
}

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    let base = row * stride;
    let q = (q4_word(base, k) >> (8u * (k & 3u))) & 15u;
    return (f32(q) - 8.0) * q4_scale(base, stride, k);
}

// Four consecutive values starting at k, a multiple of 4 (so inside one block and one word).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let base = row * stride;
    let v = q4_word(base, k);
    let q = vec4<u32>(v, v >> 8u, v >> 16u, v >> 24u) & vec4<u32>(15u);
    return (vec4<f32>(q) - vec4<f32>(8.0)) * q4_scale(base, stride, k);
}

// Eight consecutive values starting at k, a multiple of 8 (so inside one block): the nibbles
// of two adjacent words at an even offset (one texel in textures), with the block's scale
// loaded once.
fn w8(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 2> {
    let base = row * stride;
    let d = q4_scale(base, stride, k);
    let pair = w_words2(base + (k >> 5u) * 4u + ((k & 15u) >> 2u)) >> vec2<u32>(((k >> 4u) & 1u) * 4u);
    var out: array<vec4<f32>, 2>;
    for (var i = 0u; i < 2u; i++) {
        let v = pair[i];
        let q = vec4<u32>(v, v >> 8u, v >> 16u, v >> 24u) & vec4<u32>(15u);
        out[i] = (vec4<f32>(q) - vec4<f32>(8.0)) * d;
    }
    return out;
}

// The dot product of the 32 values k .. k + 31 of a row (k a multiple of 32: one block) with
// `a`, 8 groups of 4 in the same order; word i of the block holds values 4i .. 4i + 3 in its
// low nibbles and 16 + 4i .. 16 + 4i + 3 in its high ones. Flipping the top bit of every
// nibble (xor 0x88888888) makes each nibble the 4-bit two's complement of q - 8, which a left
// shift to the top of the word and an arithmetic right shift by 28 sign-extend: two integer
// operations per value instead of shift, mask, subtract, and the scale multiplies the block's
// sum once instead of every value.
fn w_block_dot(row: u32, stride: u32, k: u32, a: array<vec4<f32>, 8>) -> f32 {
    let base = row * stride;
    let words = bitcast<vec4<i32>>(w_words4(base + (k >> 5u) * 4u) ^ vec4<u32>(0x88888888u));
    var sum = 0.0;
    for (var i = 0u; i < 4u; i++) {
        let v = words[i];
        let lo = vec4<i32>(v << 28u, v << 20u, v << 12u, v << 4u) >> vec4<u32>(28u);
        let hi = vec4<i32>(v << 24u, v << 16u, v << 8u, v) >> vec4<u32>(28u);
        sum += dot(a[i], vec4<f32>(lo)) + dot(a[i + 4u], vec4<f32>(hi));
    }
    return sum * q4_scale(base, stride, k);
}
