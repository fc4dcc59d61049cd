//! A 32-bit little-endian ELF read just far enough: allocated section sizes and function symbols.

use super::*;

/// Sizes of the allocated sections of a 32-bit little-endian ELF: (name, flags, size).
pub(super) fn elf_sections(bytes: &[u8]) -> Result<Vec<(String, u32, u64)>> {
    ensure!(bytes.len() > 52 && &bytes[..4] == b"\x7fELF" && bytes[4] == 1 && bytes[5] == 1, "not a 32-bit little-endian ELF");
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as usize;
    let (shoff, shentsize, shnum, shstrndx) = (u32_at(0x20), u16_at(0x2e), u16_at(0x30), u16_at(0x32));
    ensure!(shoff + shnum * shentsize <= bytes.len() && shstrndx < shnum, "truncated ELF");
    let sh = |i: usize, f: usize| u32_at(shoff + i * shentsize + f);
    let stroff = sh(shstrndx, 16);
    let mut out = Vec::new();
    for i in 0..shnum {
        let name_off = stroff + sh(i, 0);
        let end = bytes[name_off..].iter().position(|&b| b == 0).map(|p| name_off + p).unwrap_or(name_off);
        let name = String::from_utf8_lossy(&bytes[name_off..end]).into_owned();
        out.push((name, sh(i, 8) as u32, sh(i, 20) as u64));
    }
    Ok(out)
}

pub(super) const SHF_WRITE: u32 = 1;
pub(super) const SHF_ALLOC: u32 = 2;
/// Function symbols of the ELF: (start, size, name), sorted.
pub(super) fn elf_functions(bytes: &[u8]) -> Result<Vec<(u32, u32, String)>> {
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as usize;
    let (shoff, shentsize, shnum) = (u32_at(0x20), u16_at(0x2e), u16_at(0x30));
    let sh = |i: usize, f: usize| u32_at(shoff + i * shentsize + f);
    let mut out = Vec::new();
    for i in 0..shnum {
        if sh(i, 4) != 2 {
            continue; // SHT_SYMTAB
        }
        let (off, size, link) = (sh(i, 16), sh(i, 20), sh(i, 24));
        let stroff = sh(link, 16);
        for s in (off..off + size).step_by(16) {
            let (name, value, sz, info) = (u32_at(s), u32_at(s + 4), u32_at(s + 8), bytes[s + 12]);
            if info & 0xf != 2 || sz == 0 {
                continue; // STT_FUNC
            }
            let n0 = stroff + name;
            let end = bytes[n0..].iter().position(|&b| b == 0).map(|p| n0 + p).unwrap_or(n0);
            out.push(((value as u32) & !1, sz as u32, String::from_utf8_lossy(&bytes[n0..end]).into_owned()));
        }
    }
    out.sort();
    Ok(out)
}
