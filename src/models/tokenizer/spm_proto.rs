//! The parts of a SentencePiece `tokenizer.model` (a `ModelProto` protobuf, sentencepiece's
//! `sentencepiece_model.proto`) that a LLaMA tokenizer needs, read by hand: the pieces with
//! their scores and types, the trainer's model type and byte fallback, and the
//! normalizer's dummy prefix. Unknown fields are skipped; a truncated or malformed message
//! is an error, never a panic.

use anyhow::{anyhow, bail, Result};

/// `SentencePiece.Type`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PieceType {
    Normal,
    Unknown,
    Control,
    UserDefined,
    Unused,
    Byte,
}

impl PieceType {
    fn from_wire(value: u64) -> Result<Self> {
        Ok(match value {
            1 => Self::Normal,
            2 => Self::Unknown,
            3 => Self::Control,
            4 => Self::UserDefined,
            5 => Self::Unused,
            6 => Self::Byte,
            other => bail!("piece type {other} is not a SentencePiece type (1..=6)"),
        })
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    pub piece: String,
    pub score: f32,
    pub kind: PieceType,
}

/// `TrainerSpec.ModelType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelType {
    Unigram,
    Bpe,
    Word,
    Char,
}

/// The model, with the proto's defaults where a field is absent.
#[derive(Clone, Debug, PartialEq)]
pub struct SpmModel {
    pub pieces: Vec<Piece>,
    pub model_type: ModelType,
    pub byte_fallback: bool,
    pub add_dummy_prefix: bool,
}

/// One field of a message: its number and its value by wire type.
enum Value<'a> {
    Varint(u64),
    Bytes(&'a [u8]),
    Fixed32([u8; 4]),
    Fixed64,
}

/// Reads the fields of one protobuf message in order.
struct Fields<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    fn varint(&mut self) -> Result<u64> {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let Some(&byte) = self.bytes.get(self.pos) else { bail!("truncated varint at byte {}", self.pos) };
            self.pos += 1;
            value |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        bail!("varint longer than 10 bytes at byte {}", self.pos)
    }

    fn take(&mut self, len: usize) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(len).filter(|&end| end <= self.bytes.len());
        let Some(end) = end else { bail!("a {len}-byte field at byte {} runs past the end", self.pos) };
        let out = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    /// The next field, or `None` at the end of the message.
    fn next_field(&mut self) -> Result<Option<(u64, Value<'a>)>> {
        if self.pos == self.bytes.len() {
            return Ok(None);
        }
        let key = self.varint()?;
        let number = key >> 3;
        let value = match key & 7 {
            0 => Value::Varint(self.varint()?),
            1 => {
                self.take(8)?;
                Value::Fixed64
            }
            2 => {
                let len = usize::try_from(self.varint()?).unwrap_or(usize::MAX);
                Value::Bytes(self.take(len)?)
            }
            5 => Value::Fixed32(self.take(4)?.try_into().expect("4 bytes taken")),
            other => bail!("field {number}: wire type {other} is not supported"),
        };
        Ok(Some((number, value)))
    }
}

fn bytes<'a>(value: Value<'a>, field: &str) -> Result<&'a [u8]> {
    match value {
        Value::Bytes(b) => Ok(b),
        _ => bail!("{field}: expected a length-delimited field"),
    }
}

fn varint(value: Value<'_>, field: &str) -> Result<u64> {
    match value {
        Value::Varint(v) => Ok(v),
        _ => bail!("{field}: expected a varint field"),
    }
}

fn piece(message: &[u8]) -> Result<Piece> {
    let mut piece = Piece { piece: String::new(), score: 0.0, kind: PieceType::Normal };
    let mut fields = Fields::new(message);
    while let Some((number, value)) = fields.next_field()? {
        match number {
            1 => {
                piece.piece =
                    String::from_utf8(bytes(value, "piece")?.to_vec()).map_err(|_| anyhow!("piece: not UTF-8"))?
            }
            2 => match value {
                Value::Fixed32(b) => piece.score = f32::from_le_bytes(b),
                _ => bail!("score: expected a 32-bit float"),
            },
            3 => piece.kind = PieceType::from_wire(varint(value, "type")?)?,
            _ => {}
        }
    }
    Ok(piece)
}

/// `TrainerSpec` fields 3 (`model_type`) and 35 (`byte_fallback`) into `model`.
fn trainer_spec(message: &[u8], model: &mut SpmModel) -> Result<()> {
    let mut fields = Fields::new(message);
    while let Some((number, value)) = fields.next_field()? {
        match number {
            3 => {
                model.model_type = match varint(value, "trainer_spec.model_type")? {
                    1 => ModelType::Unigram,
                    2 => ModelType::Bpe,
                    3 => ModelType::Word,
                    4 => ModelType::Char,
                    other => bail!("trainer_spec.model_type {other} is not a SentencePiece model type (1..=4)"),
                }
            }
            35 => model.byte_fallback = varint(value, "trainer_spec.byte_fallback")? != 0,
            _ => {}
        }
    }
    Ok(())
}

/// `NormalizerSpec` field 3 (`add_dummy_prefix`).
fn normalizer_spec(message: &[u8], model: &mut SpmModel) -> Result<()> {
    let mut fields = Fields::new(message);
    while let Some((number, value)) = fields.next_field()? {
        if number == 3 {
            model.add_dummy_prefix = varint(value, "normalizer_spec.add_dummy_prefix")? != 0;
        }
    }
    Ok(())
}

impl SpmModel {
    /// Parses a serialised `ModelProto` (the caller names the file in errors).
    pub fn parse(data: &[u8]) -> Result<Self> {
        let mut model = SpmModel {
            pieces: Vec::new(),
            model_type: ModelType::Unigram,
            byte_fallback: false,
            add_dummy_prefix: true,
        };
        let mut fields = Fields::new(data);
        while let Some((number, value)) = fields.next_field()? {
            match number {
                1 => {
                    let index = model.pieces.len();
                    let p = piece(bytes(value, "pieces")?).map_err(|e| anyhow!("pieces[{index}]: {e}"))?;
                    model.pieces.push(p);
                }
                2 => trainer_spec(bytes(value, "trainer_spec")?, &mut model)?,
                3 => normalizer_spec(bytes(value, "normalizer_spec")?, &mut model)?,
                _ => {}
            }
        }
        if model.pieces.is_empty() {
            bail!("no pieces (not a SentencePiece model)");
        }
        Ok(model)
    }
}
