//! A minimal, non-executing pickle reader for PyTorch state dicts.
//!
//! It interprets protocols 2 to 5 (torch's legacy files are protocol 2; the zip format's `data.pkl`
//! is 2 by default) with only the opcodes a state_dict uses. Nothing is ever imported or executed:
//! `GLOBAL`/`STACK_GLOBAL` resolve against a fixed allowlist ([`Global`]); any other name is an
//! error naming it. `REDUCE` is interpreted only for the allowlisted callables.
//!
//! Objects live in an arena and values are small handles, so `BINGET` never copies data and memory
//! is linear in the input. Every length is checked against the remaining input before anything is
//! allocated, and the memo, stack and arena have explicit bounds ([`limits`]).
#![forbid(unsafe_code)]

use std::collections::HashMap;

use crate::error::{ibail, ierr, Result};
use crate::tensor::TensorDType;

/// Bounds on untrusted pickles.
pub mod limits {
    /// Most memo entries.
    pub const MAX_MEMO: usize = 1 << 20;
    /// Most objects created.
    pub const MAX_OBJECTS: usize = 1 << 22;
    /// Deepest value stack.
    pub const MAX_STACK: usize = 1 << 20;
    /// Deepest nesting of MARKs.
    pub const MAX_MARKS: usize = 1 << 16;
    /// Longest integer (LONG1/LONG4), in bytes.
    pub const MAX_LONG_BYTES: usize = 64;
    /// Longest module or class name in GLOBAL.
    pub const MAX_GLOBAL_NAME: usize = 256;
    /// Highest tensor rank.
    pub const MAX_RANK: usize = 16;
}

/// A value on the stack, in the memo or inside a container: scalars inline, everything else a handle
/// into the arena.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Obj(u32),
}

/// The only globals a pickle may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Global {
    /// `collections.OrderedDict` (also `builtins.dict`).
    Dict,
    /// `torch._utils._rebuild_tensor_v2` / `_rebuild_tensor` (v1 has no requires_grad/hooks).
    RebuildTensor,
    /// `torch._utils._rebuild_parameter` / `_rebuild_parameter_with_state`.
    RebuildParameter,
    /// `torch._tensor._rebuild_from_type_v2(func, type, args, state)`.
    RebuildFromType,
    /// `torch.<Name>Storage`.
    Storage(TensorDType),
    /// `torch.Tensor` / `torch.nn.parameter.Parameter` (only as the type argument of
    /// `_rebuild_from_type_v2`).
    TensorType,
    /// `_codecs.encode` (how protocol-2 pickles write `bytes`: `encode(str, 'latin1')`).
    CodecsEncode,
    /// `builtins.set` / `builtins.frozenset` (sets in checkpoint extras).
    Set,
}

impl Global {
    fn resolve(module: &str, name: &str) -> Option<Global> {
        Some(match (module, name) {
            ("collections", "OrderedDict") | ("builtins", "dict") | ("__builtin__", "dict") => Global::Dict,
            ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => Global::RebuildTensor,
            ("torch._utils", "_rebuild_parameter") | ("torch._utils", "_rebuild_parameter_with_state") => {
                Global::RebuildParameter
            }
            ("torch._tensor", "_rebuild_from_type_v2") => Global::RebuildFromType,
            ("torch", "Tensor") | ("torch.nn.parameter", "Parameter") => Global::TensorType,
            ("torch", s) => Global::Storage(TensorDType::from_storage_type(s)?),
            ("_codecs", "encode") => Global::CodecsEncode,
            ("builtins", "set") | ("builtins", "frozenset") | ("__builtin__", "set") => Global::Set,
            _ => return None,
        })
    }
}

/// A storage named by a persistent id.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StorageRef {
    pub dtype: TensorDType,
    pub key: String,
    pub location: String,
    /// Elements in the (root) storage.
    pub numel: u64,
    /// Legacy storage views: (view key, element offset into the root, view elements).
    pub view: Option<(String, u64, u64)>,
}

/// A tensor rebuilt (symbolically) from a storage.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TensorRef {
    /// Arena index of the [`Obj::Storage`].
    pub storage: u32,
    pub offset: u64,
    pub size: Vec<u64>,
    pub stride: Vec<u64>,
}

/// An arena object.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Obj {
    Str(String),
    Bytes(Vec<u8>),
    /// Little-endian two's complement, as LONG1/LONG4 store it.
    BigInt(Vec<u8>),
    Tuple(Vec<Value>),
    List(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    Global(Global),
    Storage(StorageRef),
    Tensor(TensorRef),
}

/// The result of one pickle: its arena and root value.
#[derive(Debug)]
pub(crate) struct Unpickled {
    pub arena: Vec<Obj>,
    pub root: Value,
    /// Bytes consumed, up to and including STOP.
    pub len: usize,
}

impl Unpickled {
    pub fn obj(&self, v: Value) -> Option<&Obj> {
        match v {
            Value::Obj(i) => self.arena.get(i as usize),
            _ => None,
        }
    }
    pub fn str(&self, v: Value) -> Option<&str> {
        match self.obj(v)? {
            Obj::Str(s) => Some(s),
            _ => None,
        }
    }
    /// Items of a tuple or list.
    pub fn seq(&self, v: Value) -> Option<&[Value]> {
        match self.obj(v)? {
            Obj::Tuple(t) | Obj::List(t) => Some(t),
            _ => None,
        }
    }
    pub fn dict(&self, v: Value) -> Option<&[(Value, Value)]> {
        match self.obj(v)? {
            Obj::Dict(d) => Some(d),
            _ => None,
        }
    }
    /// A short description of a value, for error messages.
    pub fn describe(&self, v: Value) -> String {
        match v {
            Value::None => "None".into(),
            Value::Bool(b) => format!("{b}"),
            Value::Int(i) => format!("int {i}"),
            Value::Float(f) => format!("float {f}"),
            Value::Obj(_) => match self.obj(v) {
                Some(Obj::Str(s)) => format!("str {:?}", truncate(s, 40)),
                Some(Obj::Bytes(b)) => format!("bytes of length {}", b.len()),
                Some(Obj::BigInt(_)) => "a big int".into(),
                Some(Obj::Tuple(t)) => format!("tuple of {}", t.len()),
                Some(Obj::List(t)) => format!("list of {}", t.len()),
                Some(Obj::Dict(d)) => format!("dict of {}", d.len()),
                Some(Obj::Global(g)) => format!("global {g:?}"),
                Some(Obj::Storage(s)) => format!("storage '{}'", s.key),
                Some(Obj::Tensor(_)) => "tensor".into(),
                None => "dangling reference".into(),
            },
        }
    }
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.into()
    } else {
        s.chars().take(n).collect::<String>() + "..."
    }
}

struct Vm<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Absolute offset of `buf[0]` in the file, for messages.
    base: usize,
    what: &'a str,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: HashMap<u32, Value>,
    arena: Vec<Obj>,
    /// Values copied out of existing containers so far (bounded by [`Vm::copy_budget`]).
    copied: usize,
}

/// Opcode names for messages.
fn opname(op: u8) -> &'static str {
    match op {
        b'(' => "MARK",
        b'.' => "STOP",
        b'0' => "POP",
        b'1' => "POP_MARK",
        b'2' => "DUP",
        b'F' => "FLOAT",
        b'I' => "INT",
        b'J' => "BININT",
        b'K' => "BININT1",
        b'L' => "LONG",
        b'M' => "BININT2",
        b'N' => "NONE",
        b'P' => "PERSID",
        b'Q' => "BINPERSID",
        b'R' => "REDUCE",
        b'S' => "STRING",
        b'T' => "BINSTRING",
        b'U' => "SHORT_BINSTRING",
        b'V' => "UNICODE",
        b'X' => "BINUNICODE",
        b'a' => "APPEND",
        b'b' => "BUILD",
        b'c' => "GLOBAL",
        b'd' => "DICT",
        b'}' => "EMPTY_DICT",
        b'e' => "APPENDS",
        b'g' => "GET",
        b'h' => "BINGET",
        b'i' => "INST",
        b'j' => "LONG_BINGET",
        b'l' => "LIST",
        b']' => "EMPTY_LIST",
        b'o' => "OBJ",
        b'p' => "PUT",
        b'q' => "BINPUT",
        b'r' => "LONG_BINPUT",
        b's' => "SETITEM",
        b't' => "TUPLE",
        b')' => "EMPTY_TUPLE",
        b'u' => "SETITEMS",
        b'G' => "BINFLOAT",
        0x80 => "PROTO",
        0x81 => "NEWOBJ",
        0x82 => "EXT1",
        0x83 => "EXT2",
        0x84 => "EXT4",
        0x85 => "TUPLE1",
        0x86 => "TUPLE2",
        0x87 => "TUPLE3",
        0x88 => "NEWTRUE",
        0x89 => "NEWFALSE",
        0x8a => "LONG1",
        0x8b => "LONG4",
        b'B' => "BINBYTES",
        b'C' => "SHORT_BINBYTES",
        0x8c => "SHORT_BINUNICODE",
        0x8d => "BINUNICODE8",
        0x8e => "BINBYTES8",
        0x8f => "EMPTY_SET",
        0x90 => "ADDITEMS",
        0x91 => "FROZENSET",
        0x92 => "NEWOBJ_EX",
        0x93 => "STACK_GLOBAL",
        0x94 => "MEMOIZE",
        0x95 => "FRAME",
        0x96 => "BYTEARRAY8",
        0x97 => "NEXT_BUFFER",
        0x98 => "READONLY_BUFFER",
        _ => "unknown",
    }
}

impl<'a> Vm<'a> {
    fn at(&self) -> usize {
        self.base + self.pos
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.buf.len() => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            _ => ibail!(
                Truncated,
                "{} truncated: {} bytes needed at offset {}, {} left",
                self.what,
                n,
                self.at(),
                self.buf.len() - self.pos
            ),
        }
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }
    /// A length prefix, checked against what is left before anything is allocated.
    fn len(&mut self, n: u64, op: u8) -> Result<usize> {
        let left = (self.buf.len() - self.pos) as u64;
        if n > left {
            ibail!(
                Truncated,
                "{} {} at offset {} declares {} bytes but only {} remain",
                self.what,
                opname(op),
                self.at(),
                n,
                left
            );
        }
        Ok(n as usize)
    }
    fn line(&mut self) -> Result<&'a str> {
        let start = self.pos;
        let rest = &self.buf[start..];
        let limit = rest.len().min(limits::MAX_GLOBAL_NAME + 1);
        match rest[..limit].iter().position(|&b| b == b'\n') {
            Some(i) => {
                self.pos += i + 1;
                std::str::from_utf8(&rest[..i]).map_err(|_| ierr!(Format, "{} GLOBAL name at offset {} is not UTF-8", self.what, self.base + start))
            }
            None if rest.len() < limit || rest.len() <= limits::MAX_GLOBAL_NAME => {
                ibail!(Truncated, "{} GLOBAL name at offset {} has no end of line", self.what, self.base + start)
            }
            None => ibail!(LimitExceeded, "{} GLOBAL name at offset {} is longer than {} bytes", self.what, self.base + start, limits::MAX_GLOBAL_NAME),
        }
    }

    /// Containers may be copied (`OrderedDict(d)`, argument tuples); the total number of values
    /// copied is bounded by a small multiple of the input so that a pickle cannot make memory grow
    /// faster than its own length.
    fn copy_budget(&self) -> usize {
        self.buf.len().saturating_mul(4).saturating_add(1 << 16)
    }
    fn charge(&mut self, n: usize) -> Result<()> {
        self.copied = self.copied.saturating_add(n);
        if self.copied > self.copy_budget() {
            ibail!(LimitExceeded, "{} copies more than {} values (offset {})", self.what, self.copy_budget(), self.at());
        }
        Ok(())
    }

    fn alloc(&mut self, o: Obj) -> Result<Value> {
        if self.arena.len() >= limits::MAX_OBJECTS {
            ibail!(LimitExceeded, "{} creates more than {} objects (offset {})", self.what, limits::MAX_OBJECTS, self.at());
        }
        self.arena.push(o);
        Ok(Value::Obj((self.arena.len() - 1) as u32))
    }
    fn push(&mut self, v: Value) -> Result<()> {
        if self.stack.len() >= limits::MAX_STACK {
            ibail!(LimitExceeded, "{} stack deeper than {} at offset {}", self.what, limits::MAX_STACK, self.at());
        }
        self.stack.push(v);
        Ok(())
    }
    fn pop(&mut self, op: u8) -> Result<Value> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            ibail!(Format, "{}: {} at offset {} pops an empty stack", self.what, opname(op), self.at() - 1);
        }
        Ok(self.stack.pop().unwrap_or(Value::None))
    }
    fn top(&mut self, op: u8) -> Result<Value> {
        let floor = self.marks.last().copied().unwrap_or(0);
        match self.stack.last() {
            Some(&v) if self.stack.len() > floor => Ok(v),
            _ => ibail!(Format, "{}: {} at offset {} needs a value on the stack", self.what, opname(op), self.at() - 1),
        }
    }
    /// Everything above the last MARK (which is removed).
    fn pop_mark(&mut self, op: u8) -> Result<Vec<Value>> {
        let Some(m) = self.marks.pop() else {
            ibail!(Format, "{}: {} at offset {} without a MARK", self.what, opname(op), self.at() - 1)
        };
        Ok(self.stack.split_off(m))
    }
    fn memo_put(&mut self, idx: u32, v: Value) -> Result<()> {
        if self.memo.len() >= limits::MAX_MEMO && !self.memo.contains_key(&idx) {
            ibail!(LimitExceeded, "{} memo exceeds {} entries (offset {})", self.what, limits::MAX_MEMO, self.at());
        }
        self.memo.insert(idx, v);
        Ok(())
    }
    fn memo_get(&mut self, idx: u32) -> Result<()> {
        match self.memo.get(&idx) {
            Some(&v) => self.push(v),
            None => ibail!(Format, "{}: memo entry {} used at offset {} was never stored", self.what, idx, self.at()),
        }
    }
    fn string(&mut self, b: &[u8], op: u8, at: usize) -> Result<Value> {
        let s = match std::str::from_utf8(b) {
            Ok(s) => s.to_owned(),
            Err(_) if matches!(op, b'T' | b'U') => b.iter().map(|&c| c as char).collect(), // py2 str: latin-1
            Err(_) => ibail!(Format, "{}: {} at offset {} is not valid UTF-8", self.what, opname(op), at),
        };
        self.alloc(Obj::Str(s))
    }

    fn obj_mut(&mut self, v: Value) -> Option<&mut Obj> {
        match v {
            Value::Obj(i) => self.arena.get_mut(i as usize),
            _ => None,
        }
    }

    fn get_global(&self, v: Value) -> Option<Global> {
        match v {
            Value::Obj(i) => match self.arena.get(i as usize) {
                Some(Obj::Global(g)) => Some(*g),
                _ => None,
            },
            _ => None,
        }
    }

    fn run(&mut self) -> Result<Value> {
        loop {
            let at = self.at();
            let op = match self.take(1) {
                Ok(b) => b[0],
                Err(_) => ibail!(Truncated, "{} ends at offset {} before its STOP opcode", self.what, at),
            };
            match op {
                0x80 => {
                    let p = self.u8()?;
                    if p > 5 {
                        ibail!(Unsupported, "{} uses pickle protocol {} (offset {}); 2..=5 are supported", self.what, p, at);
                    }
                }
                0x95 => {
                    let n = self.u64()?;
                    self.len(n, op)?; // a frame must fit in what is left; its contents are read normally
                }
                b'.' => {
                    let v = self.pop(op)?;
                    return Ok(v);
                }
                b'(' => {
                    if self.marks.len() >= limits::MAX_MARKS {
                        ibail!(LimitExceeded, "{} nests more than {} MARKs (offset {})", self.what, limits::MAX_MARKS, at);
                    }
                    self.marks.push(self.stack.len());
                }
                b'1' => {
                    self.pop_mark(op)?;
                }
                b'0' => {
                    self.pop(op)?;
                }
                b'2' => {
                    let v = self.top(op)?;
                    self.push(v)?;
                }
                b'N' => self.push(Value::None)?,
                0x88 => self.push(Value::Bool(true))?,
                0x89 => self.push(Value::Bool(false))?,
                b'K' => {
                    let v = self.u8()? as i64;
                    self.push(Value::Int(v))?
                }
                b'M' => {
                    let v = self.u16()? as i64;
                    self.push(Value::Int(v))?
                }
                b'J' => {
                    let v = self.u32()? as i32 as i64;
                    self.push(Value::Int(v))?
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a { self.u8()? as u64 } else { self.u32()? as u64 };
                    if n as usize > limits::MAX_LONG_BYTES {
                        ibail!(LimitExceeded, "{}: {} at offset {} is {} bytes long (limit {})", self.what, opname(op), at, n, limits::MAX_LONG_BYTES);
                    }
                    let n = self.len(n, op)?;
                    let b = self.take(n)?;
                    let v = if n <= 8 {
                        // sign-extend
                        let neg = n > 0 && b[n - 1] & 0x80 != 0;
                        let mut w = if neg { [0xffu8; 8] } else { [0u8; 8] };
                        w[..n].copy_from_slice(b);
                        Value::Int(i64::from_le_bytes(w))
                    } else {
                        self.alloc(Obj::BigInt(b.to_vec()))?
                    };
                    self.push(v)?
                }
                b'G' => {
                    let b = self.take(8)?;
                    let v = f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
                    self.push(Value::Float(v))?
                }
                b'X' | 0x8c | 0x8d | b'T' | b'U' => {
                    let n = match op {
                        b'X' => self.u32()? as u64,
                        0x8c | b'U' => self.u8()? as u64,
                        b'T' => {
                            let n = self.u32()? as i32;
                            if n < 0 {
                                ibail!(Format, "{}: BINSTRING at offset {} has negative length {}", self.what, at, n);
                            }
                            n as u64
                        }
                        _ => self.u64()?,
                    };
                    let n = self.len(n, op)?;
                    let b = self.take(n)?;
                    let v = self.string(b, op, at)?;
                    self.push(v)?
                }
                b'C' | b'B' | 0x8e | 0x96 => {
                    let n = match op {
                        b'C' => self.u8()? as u64,
                        b'B' => self.u32()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len(n, op)?;
                    let b = self.take(n)?.to_vec();
                    let v = self.alloc(Obj::Bytes(b))?;
                    self.push(v)?
                }
                b')' => {
                    let v = self.alloc(Obj::Tuple(Vec::new()))?;
                    self.push(v)?
                }
                b']' => {
                    let v = self.alloc(Obj::List(Vec::new()))?;
                    self.push(v)?
                }
                b'}' => {
                    let v = self.alloc(Obj::Dict(Vec::new()))?;
                    self.push(v)?
                }
                0x8f => {
                    let v = self.alloc(Obj::List(Vec::new()))?;
                    self.push(v)?
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop(op)?);
                    }
                    items.reverse();
                    let v = self.alloc(Obj::Tuple(items))?;
                    self.push(v)?
                }
                b't' | 0x91 => {
                    let items = self.pop_mark(op)?;
                    let v = self.alloc(if op == b't' { Obj::Tuple(items) } else { Obj::List(items) })?;
                    self.push(v)?
                }
                b'l' => {
                    let items = self.pop_mark(op)?;
                    let v = self.alloc(Obj::List(items))?;
                    self.push(v)?
                }
                b'd' => {
                    let items = self.pop_mark(op)?;
                    if items.len() % 2 != 0 {
                        ibail!(Format, "{}: DICT at offset {} has an odd number of items", self.what, at);
                    }
                    let pairs = items.chunks_exact(2).map(|p| (p[0], p[1])).collect();
                    let v = self.alloc(Obj::Dict(pairs))?;
                    self.push(v)?
                }
                b'a' => {
                    let item = self.pop(op)?;
                    let list = self.top(op)?;
                    self.extend(list, vec![item], op, at)?;
                }
                b'e' | 0x90 => {
                    let items = self.pop_mark(op)?;
                    let list = self.top(op)?;
                    self.extend(list, items, op, at)?;
                }
                b's' => {
                    let v = self.pop(op)?;
                    let k = self.pop(op)?;
                    let d = self.top(op)?;
                    self.set_items(d, vec![k, v], op, at)?;
                }
                b'u' => {
                    let items = self.pop_mark(op)?;
                    if items.len() % 2 != 0 {
                        ibail!(Format, "{}: SETITEMS at offset {} has an odd number of items", self.what, at);
                    }
                    let d = self.top(op)?;
                    self.set_items(d, items, op, at)?;
                }
                b'q' => {
                    let i = self.u8()? as u32;
                    let v = self.top(op)?;
                    self.memo_put(i, v)?;
                }
                b'r' => {
                    let i = self.u32()?;
                    let v = self.top(op)?;
                    self.memo_put(i, v)?;
                }
                0x94 => {
                    let i = self.memo.len() as u32;
                    let v = self.top(op)?;
                    self.memo_put(i, v)?;
                }
                b'h' => {
                    let i = self.u8()? as u32;
                    self.memo_get(i)?;
                }
                b'j' => {
                    let i = self.u32()?;
                    self.memo_get(i)?;
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    let g = self.global(module, name, at)?;
                    self.push(g)?
                }
                0x93 => {
                    let name = self.pop(op)?;
                    let module = self.pop(op)?;
                    let (Some(m), Some(n)) = (self.str_of(module), self.str_of(name)) else {
                        ibail!(Format, "{}: STACK_GLOBAL at offset {} needs two strings", self.what, at)
                    };
                    let g = self.global(&m, &n, at)?;
                    self.push(g)?
                }
                b'R' | 0x81 => {
                    let args = self.pop(op)?;
                    let func = self.pop(op)?;
                    let v = self.call(func, args, op, at, 0)?;
                    self.push(v)?
                }
                0x92 => {
                    let _kwargs = self.pop(op)?;
                    let args = self.pop(op)?;
                    let func = self.pop(op)?;
                    let v = self.call(func, args, op, at, 0)?;
                    self.push(v)?
                }
                b'b' => {
                    // BUILD: set state on the object below. The only objects that get state in a
                    // state_dict are the OrderedDict (its `_metadata`) and tensors/parameters;
                    // neither matters here, so the state is dropped.
                    let _state = self.pop(op)?;
                    self.top(op)?;
                }
                b'Q' => {
                    let pid = self.pop(op)?;
                    let v = self.persistent_load(pid, at)?;
                    self.push(v)?
                }
                other => ibail!(
                    Unsupported,
                    "{}: opcode 0x{:02x} ({}) at offset {} is not supported in a state_dict pickle",
                    self.what,
                    other,
                    opname(other),
                    at
                ),
            }
        }
    }

    fn str_of(&self, v: Value) -> Option<String> {
        match v {
            Value::Obj(i) => match self.arena.get(i as usize) {
                Some(Obj::Str(s)) => Some(s.clone()),
                _ => None,
            },
            _ => None,
        }
    }

    fn global(&mut self, module: &str, name: &str, at: usize) -> Result<Value> {
        match Global::resolve(module, name) {
            Some(g) => self.alloc(Obj::Global(g)),
            None => ibail!(
                ForbiddenGlobal,
                "{} references the global '{}.{}' at offset {}; only the globals a state_dict needs \
                 (collections.OrderedDict, torch._utils._rebuild_tensor_v2, torch._utils._rebuild_parameter, \
                 torch.*Storage, ...) are accepted, and nothing is ever imported",
                self.what,
                module,
                name,
                at
            ),
        }
    }

    fn extend(&mut self, list: Value, items: Vec<Value>, op: u8, at: usize) -> Result<()> {
        let what = self.what;
        match self.obj_mut(list) {
            Some(Obj::List(l)) => {
                l.extend(items);
                Ok(())
            }
            _ => ibail!(Format, "{}: {} at offset {} on something that is not a list", what, opname(op), at),
        }
    }

    fn set_items(&mut self, d: Value, items: Vec<Value>, op: u8, at: usize) -> Result<()> {
        let what = self.what;
        match self.obj_mut(d) {
            Some(Obj::Dict(map)) => {
                map.extend(items.chunks_exact(2).map(|p| (p[0], p[1])));
                Ok(())
            }
            _ => ibail!(Format, "{}: {} at offset {} on something that is not a dict", what, opname(op), at),
        }
    }

    fn int_arg(&self, v: Value, what: &str, at: usize) -> Result<u64> {
        match v {
            Value::Int(i) if i >= 0 => Ok(i as u64),
            _ => ibail!(Format, "{}: tensor {} at offset {} must be a non-negative int", self.what, what, at),
        }
    }

    fn int_tuple(&self, v: Value, what: &str, at: usize) -> Result<Vec<u64>> {
        let items: &[Value] = match v {
            Value::Obj(i) => match self.arena.get(i as usize) {
                Some(Obj::Tuple(t)) | Some(Obj::List(t)) => t,
                _ => ibail!(Format, "{}: tensor {} at offset {} is not a tuple", self.what, what, at),
            },
            _ => ibail!(Format, "{}: tensor {} at offset {} is not a tuple", self.what, what, at),
        };
        if items.len() > limits::MAX_RANK {
            ibail!(LimitExceeded, "{}: tensor {} at offset {} has rank {} (limit {})", self.what, what, at, items.len(), limits::MAX_RANK);
        }
        items.iter().map(|&x| self.int_arg(x, what, at)).collect()
    }

    fn call(&mut self, func: Value, args: Value, op: u8, at: usize, depth: usize) -> Result<Value> {
        let Some(g) = self.get_global(func) else {
            ibail!(Format, "{}: {} at offset {} calls something that is not an accepted global", self.what, opname(op), at)
        };
        let n = self.seq_len(args);
        self.charge(n)?;
        let argv: Vec<Value> = match args {
            Value::Obj(i) => match self.arena.get(i as usize) {
                Some(Obj::Tuple(t)) => t.clone(),
                _ => ibail!(Format, "{}: {} at offset {}: arguments are not a tuple", self.what, opname(op), at),
            },
            _ => ibail!(Format, "{}: {} at offset {}: arguments are not a tuple", self.what, opname(op), at),
        };
        match g {
            Global::Dict => {
                if let Some(&a) = argv.first() {
                    // OrderedDict(iterable of pairs) / dict(mapping)
                    let n = self.seq_len(a);
                    self.charge(n)?;
                    let pairs: Vec<(Value, Value)> = match self.arena.get(match a {
                        Value::Obj(i) => i as usize,
                        _ => usize::MAX,
                    }) {
                        Some(Obj::Dict(d)) => d.clone(),
                        Some(Obj::List(l)) | Some(Obj::Tuple(l)) => {
                            let l = l.clone();
                            let mut out = Vec::with_capacity(l.len());
                            for p in l {
                                match self.seq_of(p)? {
                                    Some(kv) if kv.len() == 2 => out.push((kv[0], kv[1])),
                                    _ => ibail!(Format, "{}: OrderedDict argument at offset {} is not a list of pairs", self.what, at),
                                }
                            }
                            out
                        }
                        _ => ibail!(Format, "{}: OrderedDict argument at offset {} is not a mapping", self.what, at),
                    };
                    self.alloc(Obj::Dict(pairs))
                } else {
                    self.alloc(Obj::Dict(Vec::new()))
                }
            }
            Global::Set => {
                let items = match argv.first() {
                    Some(&a) => self.seq_of(a)?.unwrap_or_default(),
                    None => Vec::new(),
                };
                self.alloc(Obj::List(items))
            }
            Global::CodecsEncode => {
                let s = argv.first().and_then(|&v| self.str_of(v));
                let enc = argv.get(1).and_then(|&v| self.str_of(v));
                match (s, enc.as_deref()) {
                    (Some(s), Some("latin1") | Some("latin-1")) => {
                        let mut b = Vec::with_capacity(s.len());
                        for c in s.chars() {
                            if (c as u32) > 255 {
                                ibail!(Format, "{}: _codecs.encode at offset {}: character outside latin-1", self.what, at);
                            }
                            b.push(c as u32 as u8);
                        }
                        self.alloc(Obj::Bytes(b))
                    }
                    (Some(s), Some("utf-8") | Some("utf8")) => self.alloc(Obj::Bytes(s.into_bytes())),
                    _ => ibail!(Unsupported, "{}: _codecs.encode at offset {} with unsupported arguments", self.what, at),
                }
            }
            Global::RebuildTensor => {
                if argv.len() < 4 {
                    ibail!(Format, "{}: _rebuild_tensor_v2 at offset {} has {} arguments, needs at least 4", self.what, at, argv.len());
                }
                let storage = match argv[0] {
                    Value::Obj(i) if matches!(self.arena.get(i as usize), Some(Obj::Storage(_))) => i,
                    other => ibail!(Format, "{}: _rebuild_tensor_v2 at offset {}: first argument is not a storage ({:?})", self.what, at, other),
                };
                let offset = self.int_arg(argv[1], "storage offset", at)?;
                let size = self.int_tuple(argv[2], "size", at)?;
                let stride = self.int_tuple(argv[3], "stride", at)?;
                if size.len() != stride.len() {
                    ibail!(Format, "{}: tensor at offset {} has {} sizes but {} strides", self.what, at, size.len(), stride.len());
                }
                self.alloc(Obj::Tensor(TensorRef { storage, offset, size, stride }))
            }
            Global::RebuildParameter => match argv.first() {
                Some(&t) if matches!(self.obj_ref(t), Some(Obj::Tensor(_))) => Ok(t),
                _ => ibail!(Format, "{}: _rebuild_parameter at offset {}: first argument is not a tensor", self.what, at),
            },
            Global::RebuildFromType => {
                // _rebuild_from_type_v2(func, new_type, args, state): apply func to args.
                if argv.len() < 3 {
                    ibail!(Format, "{}: _rebuild_from_type_v2 at offset {} has {} arguments", self.what, at, argv.len());
                }
                match self.get_global(argv[1]) {
                    Some(Global::TensorType) => {}
                    _ => ibail!(ForbiddenGlobal, "{}: _rebuild_from_type_v2 at offset {} rebuilds a type other than torch.Tensor / Parameter", self.what, at),
                }
                if depth >= 2 {
                    ibail!(Format, "{}: _rebuild_from_type_v2 at offset {} is nested too deeply", self.what, at);
                }
                self.call(argv[0], argv[2], op, at, depth + 1)
            }
            Global::Storage(_) | Global::TensorType => {
                ibail!(Unsupported, "{}: {} at offset {} constructs a storage or tensor type directly", self.what, opname(op), at)
            }
        }
    }

    fn obj_ref(&self, v: Value) -> Option<&Obj> {
        match v {
            Value::Obj(i) => self.arena.get(i as usize),
            _ => None,
        }
    }

    fn seq_len(&self, v: Value) -> usize {
        match self.obj_ref(v) {
            Some(Obj::Tuple(t)) | Some(Obj::List(t)) => t.len(),
            Some(Obj::Dict(d)) => d.len() * 2,
            _ => 0,
        }
    }

    /// A copy of a tuple's or list's items, charged against the copy budget.
    fn seq_of(&mut self, v: Value) -> Result<Option<Vec<Value>>> {
        let n = self.seq_len(v);
        self.charge(n)?;
        Ok(match self.obj_ref(v) {
            Some(Obj::Tuple(t)) | Some(Obj::List(t)) => Some(t.clone()),
            _ => None,
        })
    }

    /// torch's `persistent_load`: `('storage', StorageType, key, location, numel[, view])`.
    fn persistent_load(&mut self, pid: Value, at: usize) -> Result<Value> {
        let Some(items) = self.seq_of(pid)? else {
            ibail!(Format, "{}: persistent id at offset {} is not a tuple", self.what, at)
        };
        let tag = items.first().and_then(|&v| self.str_of(v));
        if tag.as_deref() != Some("storage") || items.len() < 5 {
            ibail!(Unsupported, "{}: persistent id at offset {} is not a ('storage', type, key, location, numel) tuple", self.what, at);
        }
        let dtype = match self.get_global(items[1]) {
            Some(Global::Storage(d)) => d,
            _ => ibail!(Format, "{}: persistent id at offset {}: second item is not a torch.*Storage type", self.what, at),
        };
        let key = match items[2] {
            Value::Int(i) => i.to_string(),
            v => self.str_of(v).ok_or_else(|| ierr!(Format, "{}: storage key at offset {} is not a string", self.what, at))?,
        };
        let location = self.str_of(items[3]).unwrap_or_else(|| "?".into());
        let numel = self.int_arg(items[4], "storage size", at)?;
        let view = match items.get(5) {
            None | Some(Value::None) => None,
            Some(&v) => match self.seq_of(v)? {
                Some(t) if t.len() == 3 => {
                    let vk = self.str_of(t[0]).unwrap_or_default();
                    Some((vk, self.int_arg(t[1], "view offset", at)?, self.int_arg(t[2], "view size", at)?))
                }
                _ => ibail!(Format, "{}: storage view metadata at offset {} is not (key, offset, size)", self.what, at),
            },
        };
        self.alloc(Obj::Storage(StorageRef { dtype, key, location, numel, view }))
    }
}

/// Run one pickle starting at `buf[0]` (`base` is its absolute offset, `what` names it in errors).
pub(crate) fn unpickle(buf: &[u8], base: usize, what: &str) -> Result<Unpickled> {
    let mut vm = Vm {
        buf,
        pos: 0,
        base,
        what,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        arena: Vec::new(),
        copied: 0,
    };
    let root = vm.run()?;
    Ok(Unpickled { arena: vm.arena, root, len: vm.pos })
}
