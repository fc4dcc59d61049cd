//! `profile`: executed instructions per function and class from a QEMU `in_asm,exec` log,
//! with a Cortex-M4 cycle estimate from the TRM's instruction timings.

use super::*;

/// Cortex-M4 cycles of an instruction class (TRM r0p1, tables 3-1 and 7-1), no wait states:
/// (class, cycles). Loads are counted at 2 (1 when pipelined after another load: not modelled),
/// taken branches at 1 + 2 (pipeline refill), multiple loads/stores at 1 + registers.
pub(super) fn m4_cycles(mnemonic: &str, ops: &str) -> (&'static str, f64) {
    let m = mnemonic.trim_end_matches(".w").trim_end_matches(".n");
    let regs = || ops.matches(',').count() as f64 + 1.0;
    let m = m.split('.').next().unwrap_or(m);
    match m {
        "vdiv" | "vsqrt" => ("fp div/sqrt", 14.0),
        "vmla" | "vmls" | "vnmla" | "vnmls" => ("fp mac", 3.0),
        "vfma" | "vfms" | "vfnma" | "vfnms" => ("fp fused mac", 3.0),
        "vldr" | "vstr" => ("fp load/store", 2.0),
        "vpush" | "vpop" | "vldmia" | "vstmia" | "vldmdb" | "vstmdb" | "vldm" | "vstm" => ("fp load/store multiple", 1.0 + regs()),
        "vmov" | "vmrs" | "vmsr" => ("fp move", 1.0),
        _ if m.starts_with('v') => ("fp arithmetic", 1.0),
        "ldr" | "ldrb" | "ldrh" | "ldrsb" | "ldrsh" | "ldrd" | "str" | "strb" | "strh" | "strd" | "ldrex" | "strex" => ("load/store", 2.0),
        "push" | "pop" | "ldm" | "stm" | "ldmia" | "stmia" | "ldmdb" | "stmdb" => ("load/store multiple", 1.0 + regs()),
        "b" | "bl" | "blx" | "bx" | "cbz" | "cbnz" | "tbb" | "tbh" => ("branch", 3.0),
        _ if m.starts_with('b') && m.len() == 3 => ("conditional branch", 2.0),
        "sdiv" | "udiv" => ("integer divide", 6.0),
        "umull" | "smull" | "umlal" | "smlal" => ("long multiply", 1.0),
        _ => ("integer", 1.0),
    }
}

pub(super) fn profile(elf: &Path, log: &Path) -> Result<()> {
    let bytes = std::fs::read(elf)?;
    let funcs = elf_functions(&bytes)?;
    // The firmware's marker instructions (main.rs `profile_begin`, `profile_end`).
    let (mut begin, mut end) = (u32::MAX, u32::MAX);
    let func_of = |pc: u32| -> &str {
        let i = funcs.partition_point(|f| f.0 <= pc);
        if i > 0 && pc < funcs[i - 1].0 + funcs[i - 1].1 {
            &funcs[i - 1].2
        } else {
            "?"
        }
    };
    // PC -> (mnemonic, operands) from the in_asm blocks; counts from the exec lines.
    // Streamed: the log of a whole run is large (it can be a FIFO).
    use std::io::BufRead as _;
    let reader = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(log).with_context(|| format!("opening {}", log.display()))?);
    let mut insn: HashMap<u32, (String, String)> = HashMap::new();
    let mut count: HashMap<u32, u64> = HashMap::new();
    let (mut on, mut windows, mut last_pc) = (false, 0u64, u32::MAX);
    // TRM cycles of each window (each step), for the worst step.
    let (mut window_cycles, mut cur_cycles) = (Vec::<f64>::new(), 0.0f64);
    for l in reader.split(b'\n') {
        let l = l?;
        let l = String::from_utf8_lossy(&l);
        if let Some(rest) = l.strip_prefix("0x") {
            // "0x00000868:  b580       push     {r7, lr}"
            let Some((addr, dis)) = rest.split_once(':') else {
                continue;
            };
            let Ok(pc) = u32::from_str_radix(addr, 16) else {
                continue;
            };
            // Encoding: one or two groups of 4 hex digits, then mnemonic and operands.
            let mut it = dis.split_whitespace().skip_while(|t| t.len() == 4 && t.chars().all(|c| c.is_ascii_hexdigit()));
            let (Some(m), ops) = (it.next(), it.collect::<Vec<_>>().join(" ")) else {
                continue;
            };
            if m == "movw" && ops.ends_with(", #0xb0b0") {
                begin = pc;
            } else if m == "movw" && ops.ends_with(", #0xe0e0") {
                end = pc;
            }
            insn.insert(pc, (m.to_string(), ops));
        } else if l.starts_with("Trace") {
            let Some(pc) = l.split('/').nth(1).and_then(|x| u32::from_str_radix(x, 16).ok()) else {
                continue;
            };
            // Under -icount a block can be logged and then abandoned (budget expired, or an
            // I/O access recompiled): the same PC twice in a row is one execution.
            if pc == last_pc {
                continue;
            }
            last_pc = pc;
            if pc == begin {
                if !on {
                    windows += 1;
                    cur_cycles = 0.0;
                }
                on = true;
            } else if pc == end {
                if on {
                    window_cycles.push(cur_cycles);
                }
                on = false;
            } else if on {
                *count.entry(pc).or_default() += 1;
                if let Some((m, ops)) = insn.get(&pc) {
                    cur_cycles += m4_cycles(m, ops).1;
                }
            }
        }
    }
    ensure!(windows > 0, "no profile window in the log");
    let total: u64 = count.values().sum();
    let mut per_fn: BTreeMap<String, u64> = BTreeMap::new();
    let mut per_class: BTreeMap<&str, (u64, f64)> = BTreeMap::new();
    let mut cycles = 0.0;
    for (&pc, &c) in &count {
        *per_fn.entry(rustc_demangle_lite(func_of(pc))).or_default() += c;
        let (m, ops) = insn.get(&pc).map(|(a, b)| (a.as_str(), b.as_str())).unwrap_or(("?", ""));
        let (class, cyc) = m4_cycles(m, ops);
        let e = per_class.entry(class).or_default();
        e.0 += c;
        e.1 += c as f64 * cyc;
        cycles += c as f64 * cyc;
    }
    let w = windows as f64;
    println!("profile: {windows} steps, {:.0} instructions/step, {:.0} cycles/step (Cortex-M4 TRM timings, 0 wait states), CPI {:.2}", total as f64 / w, cycles / w, cycles / total as f64);
    let worst = window_cycles.iter().copied().fold(0.0, f64::max);
    println!("profile: worst step {worst:.0} cycles ({:.1} µs at 168 MHz)", worst / 168.0);
    println!("\nper function (instructions/step):");
    let mut f: Vec<_> = per_fn.into_iter().collect();
    f.sort_by_key(|e| std::cmp::Reverse(e.1));
    for (n, c) in f.iter().take(25) {
        println!("{:>9.0}  {n}", *c as f64 / w);
    }
    println!("\nper class (instructions/step, cycles/step):");
    let mut c: Vec<_> = per_class.into_iter().collect();
    c.sort_by(|a, b| b.1 .1.total_cmp(&a.1 .1));
    for (n, (i, cy)) in c {
        println!("{:>9.0} {:>9.0}  {n}", i as f64 / w, cy / w);
    }
    // Per instruction, in address order (executions per step, cycles per step), for reading
    // the hot loops: RBFST_MCU_PROFILE_PCS=FILE.
    if let Some(path) = std::env::var_os("RBFST_MCU_PROFILE_PCS") {
        use std::fmt::Write as _;
        let mut pcs: Vec<_> = count.iter().collect();
        pcs.sort();
        let mut out = String::new();
        for (&pc, &c) in pcs {
            let (m, ops) = insn.get(&pc).map(|(a, b)| (a.as_str(), b.as_str())).unwrap_or(("?", ""));
            let cyc = m4_cycles(m, ops).1;
            let _ = writeln!(out, "{pc:08x} {:>8.2} {:>8.2}  {m} {ops}  <{}>", c as f64 / w, c as f64 * cyc / w, rustc_demangle_lite(func_of(pc)));
        }
        std::fs::write(&path, out).with_context(|| format!("writing {}", std::path::Path::new(&path).display()))?;
    }
    Ok(())
}

/// Shortens a mangled Rust symbol to its path (enough to read a profile; no dependency).
pub(super) fn rustc_demangle_lite(s: &str) -> String {
    let Some(body) = s.strip_prefix("_ZN") else {
        return s.to_string();
    };
    let (mut parts, mut rest) = (Vec::new(), body);
    while let Some(d) = rest.find(|c: char| !c.is_ascii_digit()).filter(|&d| d > 0) {
        let Ok(n) = rest[..d].parse::<usize>() else {
            break;
        };
        if rest.len() < d + n {
            break;
        }
        let p = &rest[d..d + n];
        if !(p.starts_with('h') && p.len() == 17) {
            parts.push(p.replace("$LT$", "<").replace("$GT$", ">").replace("$u20$", " ").replace("$C$", ",").replace("..", "::"));
        }
        rest = &rest[d + n..];
    }
    parts.join("::")
}
