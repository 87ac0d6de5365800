// Weight loader for f16 storage packed two per u32 (`unpack2x16float`, core WGSL, so no
// SHADER_F16 feature is needed), read as words from the word source composed in front
// (words_buffer.wgsl or words_texture.wgsl). A row of K values occupies at least
// ceil(K / 2) words (`stride`); the value at k lives in word k / 2, low half for even k.

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    let pair = unpack2x16float(w_word(row * stride + k / 2u));
    return select(pair.x, pair.y, (k & 1u) == 1u);
}

// Four consecutive values starting at k, a multiple of 4 (k + 3 must be inside the row).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let pair = w_words2(row * stride + k / 2u);
    return vec4<f32>(unpack2x16float(pair.x), unpack2x16float(pair.y));
}

// Eight consecutive values starting at k, a multiple of 8 (k + 7 must be inside the row):
// four words, one texel in textures, where rows are padded to 4 words.
fn w8(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 2> {
    let q = w_words4(row * stride + k / 2u);
    return array<vec4<f32>, 2>(
        vec4<f32>(unpack2x16float(q.x), unpack2x16float(q.y)),
        vec4<f32>(unpack2x16float(q.z), unpack2x16float(q.w)),
    );
}
