// Weight words from a storage buffer: the word source composed in front of a weight loader
// (weights_*.wgsl reads its words only through w_word / w_words2 / w_words4). Word i of the
// binding is word i of the chunk's rows, `stride` words a row.
@group(0) @binding(1) var<storage, read> w: array<u32>;

fn w_word(i: u32) -> u32 {
    return w[i];
}

// Words i and i + 1 (the loaders ask for even i only, which the texture source relies on).
fn w_words2(i: u32) -> vec2<u32> {
    return vec2<u32>(w[i], w[i + 1u]);
}

// Words i .. i + 3 (the loaders ask for i a multiple of 4 within a row whose stride is a
// multiple of 4 words, which the texture source relies on).
fn w_words4(i: u32) -> vec4<u32> {
    return vec4<u32>(w[i], w[i + 1u], w[i + 2u], w[i + 3u]);
}
