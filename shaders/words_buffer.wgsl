// Weight words from a storage buffer: the word source composed in front of a weight loader
// (weights_*.wgsl reads its words only through w_word / w_words2 / w_words4). Word i of the
// binding is word i of the chunk's rows, `stride` words a row.
@group(0) @binding(1) var<storage, read> w: array<u32>;

fn w_word(i: u32) -> u32 {
    return w[i];
}

// Words i and i + 1, at any i (the loaders ask for even i wherever the row stride is a
// multiple of 4 words, which it always is in textures: words_texture.wgsl relies on that).
fn w_words2(i: u32) -> vec2<u32> {
    return vec2<u32>(w[i], w[i + 1u]);
}

// Words i .. i + 3, at any i (a multiple of 4 wherever the row stride is one).
fn w_words4(i: u32) -> vec4<u32> {
    return vec4<u32>(w[i], w[i + 1u], w[i + 2u], w[i + 3u]);
}
