// Weight words from an rgba32uint texture: the word source composed in front of a weight
// loader in place of words_buffer.wgsl. The chunk's words fill texels in order, 4 words a
// texel (word i in component i % 4 of texel i / 4) and W_TEXTURE_WIDTH texels a texture
// row (a define, a power of two: `WEIGHT_TEXTURE_WIDTH` in src/gpu/texture.rs). Rows of the
// matrix are padded to a multiple of 4 words, so the loaders' aligned pairs and quads
// (w_words2 at even i, w_words4 at i a multiple of 4) are each one texel fetch. Texel
// fetches avoid the per-lane bounds-checked loop that storage loads compile to on
// lavapipe (docs/lavapipe.md).
@group(0) @binding(1) var w: texture_2d<u32>;

fn w_texel(t: u32) -> vec4<u32> {
    return textureLoad(w, vec2<u32>(t % W_TEXTURE_WIDTH, t / W_TEXTURE_WIDTH), 0);
}

fn w_word(i: u32) -> u32 {
    return w_texel(i >> 2u)[i & 3u];
}

fn w_words2(i: u32) -> vec2<u32> {
    let t = w_texel(i >> 2u);
    return select(t.xy, t.zw, (i & 2u) != 0u);
}

fn w_words4(i: u32) -> vec4<u32> {
    return w_texel(i >> 2u);
}
