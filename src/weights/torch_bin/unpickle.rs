//! A restricted unpickler for the `data.pkl` of a torch.save state dict
//! (docs/checkpoints.md, "PyTorch .bin checkpoints"). It interprets the pickle protocol 2
//! opcodes that torch.save emits for a dict of tensors and nothing else; a GLOBAL may name
//! only `collections.OrderedDict`, `torch._utils._rebuild_tensor_v2` and the typed storage
//! classes, and REDUCE calls only those, by pattern: nothing in the file is ever executed.
//! Every other global (`os.system`, `builtins.eval`...) is an error naming it.

use std::collections::HashMap;
use std::rc::Rc;

use anyhow::{bail, Result};
use safetensors::Dtype;

/// A storage a tensor views: the archive member `data/{key}` of `numel` elements.
#[derive(Debug, Clone, PartialEq)]
pub struct StorageRef {
    pub key: String,
    pub dtype: Dtype,
    pub numel: u64,
}

/// What `_rebuild_tensor_v2` is asked to build: a strided view into a storage, in elements.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorRef {
    pub storage: StorageRef,
    pub offset: u64,
    pub size: Vec<u64>,
    pub stride: Vec<u64>,
}

/// The callables a state dict's pickle may name.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Global {
    OrderedDict,
    RebuildTensorV2,
    Storage(Dtype),
}

/// The torch storage classes and the element type of each.
const STORAGES: [(&str, Dtype); 10] = [
    ("FloatStorage", Dtype::F32),
    ("HalfStorage", Dtype::F16),
    ("BFloat16Storage", Dtype::BF16),
    ("DoubleStorage", Dtype::F64),
    ("LongStorage", Dtype::I64),
    ("IntStorage", Dtype::I32),
    ("ShortStorage", Dtype::I16),
    ("CharStorage", Dtype::I8),
    ("ByteStorage", Dtype::U8),
    ("BoolStorage", Dtype::BOOL),
];

impl Global {
    fn resolve(module: &str, name: &str) -> Result<Self> {
        Ok(match (module, name) {
            ("collections", "OrderedDict") => Self::OrderedDict,
            ("torch._utils", "_rebuild_tensor_v2") => Self::RebuildTensorV2,
            ("torch", storage) if storage.ends_with("Storage") => match STORAGES.iter().find(|(n, _)| *n == storage) {
                Some(&(_, dtype)) => Self::Storage(dtype),
                None => bail!("the storage type `torch.{storage}` is not supported (float, half, bfloat16 and the plain integer and bool storages are)"),
            },
            _ => bail!(
                "the pickle asks for the global `{module}.{name}`, which a state dict of tensors never needs; \
                 refused (ragdrive runs nothing from a checkpoint; convert it with trusted tools if you trust it)"
            ),
        })
    }
}

#[derive(Debug, Clone)]
enum Value {
    None,
    Bool,
    Int(i64),
    Str(Rc<str>),
    Tuple(Rc<Vec<Value>>),
    Dict(Rc<Vec<(Value, Value)>>),
    Global(Global),
    Storage(Rc<StorageRef>),
    Tensor(Rc<TensorRef>),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Self::None => "None",
            Self::Bool => "a bool",
            Self::Int(_) => "an int",
            Self::Str(_) => "a string",
            Self::Tuple(_) => "a tuple",
            Self::Dict(_) => "a dict",
            Self::Global(_) => "a class or function",
            Self::Storage(_) => "a storage",
            Self::Tensor(_) => "a tensor",
        }
    }
}

/// The largest memo index accepted (torch's pickles number a few per tensor).
const MAX_MEMO: u32 = 1 << 24;

struct Machine<'a> {
    code: &'a [u8],
    pos: usize,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: HashMap<u32, Value>,
}

fn non_negative(v: &Value, what: &str) -> Result<u64> {
    match v {
        Value::Int(i) if *i >= 0 => Ok(*i as u64),
        other => bail!("{what} should be a non-negative int, not {}", other.kind()),
    }
}

fn ints(v: &Value, what: &str) -> Result<Vec<u64>> {
    match v {
        Value::Tuple(items) => items.iter().map(|i| non_negative(i, what)).collect(),
        other => bail!("{what} should be a tuple of ints, not {}", other.kind()),
    }
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let Some(bytes) = self.pos.checked_add(n).and_then(|end| self.code.get(self.pos..end)) else {
            bail!("ends in the middle of an opcode's argument (truncated)");
        };
        self.pos += n;
        Ok(bytes)
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2 bytes")))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn line(&mut self) -> Result<String> {
        let rest = &self.code[self.pos..];
        let Some(end) = rest.iter().position(|&b| b == b'\n') else {
            bail!("a GLOBAL's name has no end of line (truncated)");
        };
        let text = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.pos += end + 1;
        Ok(text)
    }

    fn pop(&mut self) -> Result<Value> {
        if self.marks.last().is_some_and(|&m| m >= self.stack.len()) {
            bail!("an opcode pops past a MARK");
        }
        self.stack.pop().ok_or_else(|| anyhow::anyhow!("an opcode pops an empty stack"))
    }
    /// The values above the latest MARK, which is removed.
    fn pop_mark(&mut self) -> Result<Vec<Value>> {
        let mark = self.marks.pop().ok_or_else(|| anyhow::anyhow!("an opcode needs a MARK but there is none"))?;
        Ok(self.stack.split_off(mark))
    }
    fn top(&mut self) -> Result<&mut Value> {
        if self.marks.last().is_some_and(|&m| m >= self.stack.len()) {
            bail!("an opcode reads past a MARK");
        }
        self.stack.last_mut().ok_or_else(|| anyhow::anyhow!("an opcode reads an empty stack"))
    }
    fn memo_put(&mut self, key: u32) -> Result<()> {
        if key > MAX_MEMO {
            bail!("memo index {key} is larger than any state dict needs");
        }
        let v = self.top()?.clone();
        self.memo.insert(key, v);
        Ok(())
    }
    fn memo_get(&mut self, key: u32) -> Result<()> {
        let v = self.memo.get(&key).cloned().ok_or_else(|| anyhow::anyhow!("memo index {key} was never stored"))?;
        self.stack.push(v);
        Ok(())
    }
    fn set_items(&mut self, items: Vec<Value>) -> Result<()> {
        if !items.len().is_multiple_of(2) {
            bail!("SETITEMS with an odd number of values");
        }
        let Value::Dict(dict) = self.top()? else {
            bail!("SETITEM(S) on something that is not a dict");
        };
        let dict = Rc::make_mut(dict);
        let mut it = items.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            dict.push((k, v));
        }
        Ok(())
    }

    /// BINPERSID: torch's `('storage', StorageType, key, location, numel)`.
    fn persistent(&mut self) -> Result<Value> {
        let Value::Tuple(pid) = self.pop()? else {
            bail!("a persistent id that is not a tuple");
        };
        match pid.as_slice() {
            [Value::Str(tag), Value::Global(Global::Storage(dtype)), Value::Str(key), Value::Str(_location), numel]
                if &**tag == "storage" =>
            {
                let numel = non_negative(numel, "a storage's element count")?;
                Ok(Value::Storage(Rc::new(StorageRef { key: key.to_string(), dtype: *dtype, numel })))
            }
            _ => bail!("a persistent id that is not torch's ('storage', type, key, location, numel)"),
        }
    }

    /// REDUCE: only `OrderedDict()` and `_rebuild_tensor_v2(...)`.
    fn reduce(&mut self) -> Result<Value> {
        let args = self.pop()?;
        let callable = self.pop()?;
        let Value::Tuple(args) = args else {
            bail!("REDUCE with arguments that are not a tuple");
        };
        match callable {
            Value::Global(Global::OrderedDict) if args.is_empty() => Ok(Value::Dict(Rc::default())),
            Value::Global(Global::RebuildTensorV2) if (6..=7).contains(&args.len()) => {
                let Value::Storage(storage) = &args[0] else {
                    bail!("_rebuild_tensor_v2 given {} instead of a storage", args[0].kind());
                };
                let size = ints(&args[2], "a tensor's size")?;
                let stride = ints(&args[3], "a tensor's stride")?;
                if size.len() != stride.len() {
                    bail!("a tensor with {} sizes but {} strides", size.len(), stride.len());
                }
                Ok(Value::Tensor(Rc::new(TensorRef {
                    storage: (**storage).clone(),
                    offset: non_negative(&args[1], "a tensor's storage offset")?,
                    size,
                    stride,
                })))
            }
            other => bail!("REDUCE calls {} with {} arguments, which no state dict does", other.kind(), args.len()),
        }
    }

    /// Runs to STOP and returns the value left.
    fn run(&mut self) -> Result<Value> {
        loop {
            let at = self.pos;
            let op = self.u8().map_err(|_| anyhow::anyhow!("ends without STOP (truncated)"))?;
            let step = self.step(op);
            match step {
                Ok(Some(v)) => return Ok(v),
                Ok(None) => {}
                Err(e) => bail!("byte {at} (opcode 0x{op:02x}): {e}"),
            }
        }
    }

    fn step(&mut self, op: u8) -> Result<Option<Value>> {
        match op {
            0x80 => {
                let proto = self.u8()?;
                if proto > 2 {
                    bail!("pickle protocol {proto}; torch.save writes protocol 2, the only one read here");
                }
            }
            b'.' => {
                let v = self.pop()?;
                if !self.stack.is_empty() || !self.marks.is_empty() {
                    bail!("STOP with values left on the stack");
                }
                return Ok(Some(v));
            }
            b'(' => self.marks.push(self.stack.len()),
            b'}' => self.stack.push(Value::Dict(Rc::default())),
            b')' => self.stack.push(Value::Tuple(Rc::default())),
            b'N' => self.stack.push(Value::None),
            0x88 | 0x89 => self.stack.push(Value::Bool),
            b'K' => {
                let v = self.u8()?;
                self.stack.push(Value::Int(v as i64));
            }
            b'M' => {
                let v = self.u16()?;
                self.stack.push(Value::Int(v as i64));
            }
            b'J' => {
                let v = self.u32()? as i32;
                self.stack.push(Value::Int(v as i64));
            }
            0x8a => {
                let n = self.u8()? as usize;
                if n > 8 {
                    bail!("an int of {n} bytes, larger than any size or offset");
                }
                let bytes = self.take(n)?;
                let mut buf = if bytes.last().is_some_and(|&b| b & 0x80 != 0) { [0xff; 8] } else { [0; 8] };
                buf[..n].copy_from_slice(bytes);
                self.stack.push(Value::Int(i64::from_le_bytes(buf)));
            }
            b'X' => {
                let n = self.u32()? as usize;
                let bytes = self.take(n)?;
                let s = std::str::from_utf8(bytes).map_err(|_| anyhow::anyhow!("a string that is not UTF-8"))?;
                self.stack.push(Value::Str(s.into()));
            }
            b't' => {
                let items = self.pop_mark()?;
                self.stack.push(Value::Tuple(Rc::new(items)));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if self.stack.len() < n || self.marks.last().is_some_and(|&m| m > self.stack.len() - n) {
                    bail!("TUPLE{n} with fewer than {n} values on the stack");
                }
                let items = self.stack.split_off(self.stack.len() - n);
                self.stack.push(Value::Tuple(Rc::new(items)));
            }
            b'q' => {
                let k = self.u8()? as u32;
                self.memo_put(k)?;
            }
            b'r' => {
                let k = self.u32()?;
                self.memo_put(k)?;
            }
            b'h' => {
                let k = self.u8()? as u32;
                self.memo_get(k)?;
            }
            b'j' => {
                let k = self.u32()?;
                self.memo_get(k)?;
            }
            b'c' => {
                let module = self.line()?;
                let name = self.line()?;
                let global = Global::resolve(&module, &name)?;
                self.stack.push(Value::Global(global));
            }
            b'Q' => {
                let v = self.persistent()?;
                self.stack.push(v);
            }
            b'R' => {
                let v = self.reduce()?;
                self.stack.push(v);
            }
            b'b' => {
                // A state dict's `_metadata` attribute (module versions), set on the dict.
                let _state = self.pop()?;
                if !matches!(self.top()?, Value::Dict(_)) {
                    bail!("BUILD on {}, which no state dict does", self.top()?.kind());
                }
            }
            b's' => {
                let v = self.pop()?;
                let k = self.pop()?;
                self.set_items(vec![k, v])?;
            }
            b'u' => {
                let items = self.pop_mark()?;
                self.set_items(items)?;
            }
            other => bail!("opcode 0x{other:02x} is not one torch.save writes for a state dict"),
        }
        Ok(None)
    }
}

/// The tensors of a state dict pickle, in the order it lists them.
pub fn state_dict(code: &[u8]) -> Result<Vec<(String, TensorRef)>> {
    let mut machine = Machine { code, pos: 0, stack: Vec::new(), marks: Vec::new(), memo: HashMap::new() };
    let Value::Dict(entries) = machine.run()? else {
        bail!("the pickle holds no dict of tensors (a state dict is what ragdrive reads)");
    };
    entries
        .iter()
        .map(|(k, v)| {
            let Value::Str(name) = k else {
                bail!("a state dict key is {}, not a string", k.kind());
            };
            match v {
                Value::Tensor(t) => Ok((name.to_string(), (**t).clone())),
                other => bail!(
                    "entry `{name}` is {}, not a tensor (a state dict of tensors is what ragdrive reads)",
                    other.kind()
                ),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pickle of `body` between PROTO 2 and STOP.
    fn pickle(body: &[u8]) -> Vec<u8> {
        [b"\x80\x02".as_slice(), body, b"."].concat()
    }

    fn error(body: &[u8]) -> String {
        format!("{:#}", state_dict(&pickle(body)).expect_err("refused"))
    }

    /// `{'w': _rebuild_tensor_v2(('storage', FloatStorage, '0', 'cpu', 6), 1, (2, 2), (1, 2), False, OrderedDict())}`
    const TENSOR: &[u8] = b"}(X\x01\x00\x00\x00wctorch._utils\n_rebuild_tensor_v2\nq\x00((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuK\x06tQK\x01K\x02K\x02\x86K\x01K\x02\x86\x89ccollections\nOrderedDict\n)RtRu";

    #[test]
    fn a_state_dict_gives_its_views() {
        let dict = state_dict(&pickle(TENSOR)).unwrap();
        let storage = StorageRef { key: "0".into(), dtype: Dtype::F32, numel: 6 };
        assert_eq!(dict, [("w".to_string(), TensorRef { storage, offset: 1, size: vec![2, 2], stride: vec![1, 2] })]);
    }

    #[test]
    fn globals_outside_the_list_are_refused_by_name() {
        for (global, name) in [
            (b"cbuiltins\neval\n".as_slice(), "`builtins.eval`"),
            (b"cos\nsystem\n", "`os.system`"),
            (b"ctorch\nload\n", "`torch.load`"),
            (b"ctorch._utils\n_rebuild_parameter\n", "`torch._utils._rebuild_parameter`"),
        ] {
            let body = [global, b"X\x02\x00\x00\x00idR".as_slice()].concat();
            let err = error(&body);
            assert!(err.contains(name) && err.contains("byte 2 (opcode 0x63)"), "{err}");
        }
        assert!(error(b"ctorch\nComplexFloatStorage\n").contains("`torch.ComplexFloatStorage` is not supported"));
    }

    #[test]
    fn malformed_pickles_are_errors() {
        for (body, want) in [
            (b"".as_slice(), "pops an empty stack"),
            (b"}(X\x01\x00\x00\x00wK\x01u", "entry `w` is an int, not a tensor"),
            (b"}(K\x01K\x01u", "key is an int"),
            (b"K\x01", "holds no dict of tensors"),
            (b"(\x85", "TUPLE1 with fewer than 1"),
            (b"h\x07", "memo index 7 was never stored"),
            (b"X\xff\xff\xff\x00", "truncated"),
            (b"\x8a\x09", "an int of 9 bytes"),
            (b"}K\x01", "values left on the stack"),
            (b"}K\x01K\x01u", "needs a MARK"),
            (b"}(K\x01u", "odd number"),
            (b")ccollections\nOrderedDict\n)RR", "arguments that are not a tuple"),
            (b"})R", "REDUCE calls a dict with 0 arguments"),
        ] {
            let err = error(body);
            assert!(err.contains(want), "{body:?}: {err}");
        }
        assert!(format!("{:#}", state_dict(b"\x80\x02}").unwrap_err()).contains("without STOP"));
        let offset = b"tQK\x01";
        let at = TENSOR.windows(4).position(|w| w == offset).expect("the offset");
        let negative = [&TENSOR[..at + 2], b"\x8a\x01\xff", &TENSOR[at + 4..]].concat();
        assert!(error(&negative).contains("storage offset should be a non-negative int"));
    }
}
