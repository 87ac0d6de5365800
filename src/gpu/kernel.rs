//! The kernel contract: every GPU kernel is declared once, in Rust, as a [`Kernel`]: its WGSL
//! files, its variants (defines and preludes), its parameter block, its named bindings and
//! its entry points with their workgroup sizes, tiles and bindings. The recorder dispatches
//! by these names, and the `contract` test of the `kernels` target checks each declaration
//! against the composed WGSL with naga (docs/kernels.md).

use super::shaders::{Composition, Define, WgslFile};

/// Slot of the parameter block (a uniform, `p` in WGSL) in every kernel.
pub const PARAMS_SLOT: u32 = 0;

/// How an entry point may touch a binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// `var<storage, read>` (or, for weights, a `texture_2d<u32>`: words_texture.wgsl)
    Read,
    /// `var<storage, read_write>`
    ReadWrite,
    /// `var<uniform>`: a range of a buffer (x_uniform.wgsl)
    Uniform,
}

/// A binding besides the parameter block: the WGSL variable's name, its slot in bind
/// group 0, its access.
#[derive(Debug, Clone, Copy)]
pub struct Binding {
    pub name: &'static str,
    pub slot: u32,
    pub access: Access,
}

impl Binding {
    pub const fn read(name: &'static str, slot: u32) -> Self {
        Self { name, slot, access: Access::Read }
    }

    pub const fn read_write(name: &'static str, slot: u32) -> Self {
        Self { name, slot, access: Access::ReadWrite }
    }

    pub const fn uniform(name: &'static str, slot: u32) -> Self {
        Self { name, slot, access: Access::Uniform }
    }
}

/// How an entry point numbers its workgroups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grid {
    /// The shader linearises `wg.x + wg.y * nwg.x` (or the invocation equivalent): the
    /// workgroup counts along x and y multiply, and the product is split over a 2-D grid
    /// where it exceeds one dimension.
    Linear,
    /// x and y are separate grid dimensions, each at most 65535 workgroups.
    Planar,
}

/// One entry point of a kernel.
#[derive(Debug, Clone, Copy)]
pub struct Entry {
    pub name: &'static str,
    /// `@workgroup_size` in the WGSL.
    pub workgroup_size: [u32; 3],
    /// Items of the dispatch extent one workgroup covers along x and y: the grid is the
    /// extent divided by the tile, rounded up.
    pub tile: [u32; 2],
    pub grid: Grid,
    /// The bindings the entry point uses (the parameter block is always used).
    pub bindings: &'static [&'static str],
}

impl Entry {
    pub const fn linear(
        name: &'static str,
        workgroup_size: [u32; 3],
        tile: [u32; 2],
        bindings: &'static [&'static str],
    ) -> Self {
        Self { name, workgroup_size, tile, grid: Grid::Linear, bindings }
    }

    pub const fn planar(
        name: &'static str,
        workgroup_size: [u32; 3],
        tile: [u32; 2],
        bindings: &'static [&'static str],
    ) -> Self {
        Self { name, workgroup_size, tile, grid: Grid::Planar, bindings }
    }
}

/// The problem size of one dispatch along x and y, in the units of the entry's tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extent(pub [usize; 2]);

impl From<usize> for Extent {
    fn from(n: usize) -> Self {
        Self([n, 1])
    }
}

impl From<[usize; 2]> for Extent {
    fn from(xy: [usize; 2]) -> Self {
        Self(xy)
    }
}

/// Byte layout of a parameter block: its size and each member's (name, offset).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamsLayout {
    pub size: usize,
    pub fields: &'static [(&'static str, usize)],
}

/// A Rust mirror of a kernel's WGSL `struct Params`; declare it with [`kernel_params!`].
pub trait KernelParams: bytemuck::Pod {
    const LAYOUT: ParamsLayout;
}

/// Declares a `#[repr(C)]` parameter block (Pod, Default) and its [`ParamsLayout`] from
/// `size_of` and `offset_of!`. Field names must be the WGSL member names, padding included
/// (`_pad0`, `_pad1`, ...); construct with `..Default::default()` to zero the padding.
macro_rules! kernel_params {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $($(#[$field_meta:meta])* $field_vis:vis $field:ident : $ty:ty),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name {
            $($(#[$field_meta])* $field_vis $field: $ty),*
        }

        impl $crate::gpu::kernel::KernelParams for $name {
            const LAYOUT: $crate::gpu::kernel::ParamsLayout = $crate::gpu::kernel::ParamsLayout {
                size: std::mem::size_of::<$name>(),
                fields: &[$((stringify!($field), std::mem::offset_of!($name, $field))),*],
            };
        }
    };
}
pub(crate) use kernel_params;

/// One compiled specialisation of a kernel: WGSL `enable` directives first, then defines,
/// then prelude files composed before the kernel's own files.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    /// Empty for a kernel's only variant; else appended to the module name (`matmul_f16`).
    pub name: &'static str,
    /// Extensions the variant's files use (`f16`), rendered as `enable f16;` at the top of
    /// the module; the device feature each needs is the policy's to check
    /// ([`crate::gpu::KernelPolicy::weight_variant`]).
    pub enables: &'static [&'static str],
    pub defines: &'static [Define],
    pub prelude: &'static [WgslFile],
}

impl Variant {
    /// The variant list of a kernel compiled one way.
    pub const ONLY: &'static [Variant] = &[Variant { name: "", enables: &[], defines: &[], prelude: &[] }];

    pub const fn defines(name: &'static str, defines: &'static [Define]) -> Self {
        Self { name, enables: &[], defines, prelude: &[] }
    }

    pub const fn prelude(name: &'static str, prelude: &'static [WgslFile]) -> Self {
        Self { name, enables: &[], defines: &[], prelude }
    }

    /// A prelude variant whose files use WGSL extensions (`enable` directives).
    pub const fn prelude_enabling(
        name: &'static str,
        enables: &'static [&'static str],
        prelude: &'static [WgslFile],
    ) -> Self {
        Self { name, enables, defines: &[], prelude }
    }

    /// The device features the variant's `enable` directives need; an extension without a
    /// known feature is a declaration error.
    pub fn features(&self) -> wgpu::Features {
        self.enables.iter().fold(wgpu::Features::empty(), |features, extension| {
            features
                | match *extension {
                    "f16" => wgpu::Features::SHADER_F16,
                    other => panic!("variant `{}`: no device feature is known for `enable {other};`", self.name),
                }
        })
    }

    /// The value of one of the variant's defines.
    pub fn define(&self, name: &str) -> Option<u32> {
        self.defines.iter().find(|d| d.name == name).map(|d| d.value)
    }
}

/// A kernel's declaration.
#[derive(Debug)]
pub struct Kernel {
    pub name: &'static str,
    /// The kernel's WGSL files, composed in this order after the variant's prelude.
    pub sources: &'static [WgslFile],
    /// The WGSL `struct Params` at [`PARAMS_SLOT`].
    pub params: ParamsLayout,
    pub bindings: &'static [Binding],
    pub entries: &'static [Entry],
    /// At least one; [`Variant::ONLY`] for a kernel compiled one way.
    pub variants: &'static [Variant],
}

/// A kernel in one variant: one shader module.
#[derive(Debug, Clone, Copy)]
pub struct KernelModule {
    pub kernel: &'static Kernel,
    pub variant: &'static Variant,
}

impl Kernel {
    /// Every variant, as the modules the engine may compile.
    pub fn modules(&'static self) -> impl Iterator<Item = KernelModule> {
        self.variants.iter().map(move |variant| KernelModule { kernel: self, variant })
    }

    /// The variant called `name`; a kernel without it is a declaration error.
    pub fn variant(&'static self, name: &str) -> KernelModule {
        let variant = self
            .variants
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("kernel `{}` declares no variant `{name}`", self.name));
        KernelModule { kernel: self, variant }
    }

    pub fn entry(&self, name: &str) -> Option<&'static Entry> {
        self.entries.iter().find(|e| e.name == name)
    }

    pub fn binding(&self, name: &str) -> Option<&'static Binding> {
        self.bindings.iter().find(|b| b.name == name)
    }
}

/// A kernel compiled one way is its own module.
impl From<&'static Kernel> for KernelModule {
    fn from(kernel: &'static Kernel) -> Self {
        assert!(kernel.variants.len() == 1, "kernel `{}` has several variants: name one", kernel.name);
        KernelModule { kernel, variant: &kernel.variants[0] }
    }
}

impl KernelModule {
    /// `kernel` or `kernel_variant`: the module's label and cache key.
    pub fn name(&self) -> String {
        if self.variant.name.is_empty() {
            self.kernel.name.to_string()
        } else {
            format!("{}_{}", self.kernel.name, self.variant.name)
        }
    }

    /// The module's parts in composition order.
    pub fn composition(&self) -> Composition<'static> {
        let files = self.variant.prelude.iter().chain(self.kernel.sources).copied().collect();
        Composition { enables: self.variant.enables, defines: self.variant.defines, files }
    }

    /// The composed WGSL text.
    pub fn text(&self) -> String {
        self.composition().text()
    }
}
