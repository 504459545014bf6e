"""Processor-in-the-loop by emulation: the exported controller on Cortex-M (docs/embedded.md).

A replay harness (``main.c``) feeds a recorded input sequence (reference, measured
position) to ``nnbc_ctrl_step`` and prints every command as the hexadecimal bits of the
IEEE value.  The same harness is built

* for the host (``cc``), and
* for an MPS2 board with ``arm-none-eabi-gcc`` (Cortex-M4F: ``float``, single-precision
  FPU; Cortex-M7: ``double``, double-precision FPU), bare metal with a minimal start-up
  file and semihosting for the output, and run under ``qemu-system-arm``
  (``mps2-an386`` for the M4, ``mps2-an500`` for the M7),

and the two outputs are compared bit for bit.  The ARM object of the controller is
measured with ``arm-none-eabi-size`` (code and constant data) and ``-fstack-usage``.

Install (Debian/Ubuntu)::

    apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

#: target name -> (cpu flags, QEMU machine, QEMU cpu, scalar type)
TARGETS = {
    "cortex-m4f": (["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"],
                   "mps2-an386", "cortex-m4", "float"),
    "cortex-m7": (["-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16"],
                  "mps2-an500", "cortex-m7", "double"),
}

ARM_CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2",
              "-ffp-contract=off", "-fno-fast-math", "-ffunction-sections",
              "-fdata-sections"]

TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm")
INSTALL = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"


def missing_tools() -> list:
    """The cross tools not on PATH."""
    return [t for t in TOOLS if shutil.which(t) is None]


_MAIN_C = r"""/* Replay harness: feeds the recorded inputs to nnbc_ctrl_step and prints each
   command's IEEE bits in hex, one per line. */
#include <stdint.h>
#include <string.h>

#include "nnbc_ctrl.h"
#include "inputs.h"

void nnbc_out(const char *line); /* host: stdout; target: semihosting */

static nnbc_ctrl_state st; /* static storage, as on the target */

static void hex_line(char *buf, const nnbc_real v)
{
    static const char digits[] = "0123456789abcdef";
#if NNBC_REAL_BITS == 64
    uint64_t b;
#else
    uint32_t b;
#endif
    int i, nd = (int)(2 * sizeof(b));
    memcpy(&b, &v, sizeof(b));
    for (i = nd - 1; i >= 0; --i) {
        buf[i] = digits[b & 0xfu];
        b >>= 4;
    }
    buf[nd] = '\n';
    buf[nd + 1] = '\0';
}

int nnbc_replay(void)
{
    char buf[24];
    int k;
    nnbc_ctrl_init(&st);
    for (k = 0; k < NNBC_IN_N; ++k) {
        nnbc_real u = nnbc_ctrl_step(&st, nnbc_in_ref[k], nnbc_in_y[k]);
        hex_line(buf, u);
        nnbc_out(buf);
    }
    return nnbc_ctrl_fault(&st);
}
"""

_HOST_C = r"""#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "nnbc_ctrl.h"
#include "inputs.h"

int nnbc_replay(void);

void nnbc_out(const char *line)
{
    fputs(line, stdout);
}

int main(int argc, char **argv)
{
    if (argc > 1) { /* benchmark: ns per step over argv[1] steps (inputs cycled) */
        static nnbc_ctrl_state s;
        long n = atol(argv[1]), k;
        struct timespec t0, t1;
        volatile nnbc_real sink = 0;
        nnbc_real acc = 0;
        nnbc_ctrl_init(&s);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        n = (n + NNBC_IN_N - 1) / NNBC_IN_N * NNBC_IN_N; /* whole passes */
        for (k = 0; k < n; k += NNBC_IN_N) {
            int i;
            for (i = 0; i < NNBC_IN_N; ++i) {
                acc += nnbc_ctrl_step(&s, nnbc_in_ref[i], nnbc_in_y[i]);
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        sink = acc;
        (void)sink;
        printf("%.3f\n", ((double)(t1.tv_sec - t0.tv_sec) * 1e9
                          + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n);
        return 0;
    }
    return nnbc_replay();
}
"""

_TARGET_C = r"""/* Bare-metal start-up for the MPS2 boards under QEMU: vector table, FPU on, .data
   and .bss, then the replay; output and exit by semihosting. */
#include <stdint.h>

int nnbc_replay(void);

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void nnbc_out(const char *line)
{
    semihost(0x04, line); /* SYS_WRITE0 */
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    int fault;
    /* CP10, CP11 full access: the FPU */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb");
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0u;
    }
    fault = nnbc_replay();
    nnbc_out(fault ? "fault\n" : "done\n");
    /* SYS_EXIT; on AArch32 r1 is the reason itself: ADP_Stopped_ApplicationExit */
    semihost(0x18, (const void *)0x20026u);
    for (;;) {
    }
}

static void Default_Handler(void)
{
    nnbc_out("hard fault\n");
    semihost(0x18, (const void *)0x20023u); /* ADP_Stopped_RunTimeErrorUnknown */
    for (;;) {
    }
}

__attribute__((section(".vectors"), used))
static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0,
    Default_Handler, Default_Handler, 0, Default_Handler, Default_Handler,
};
"""

_LD = """/* MPS2 (AN386 / AN500): code in the 4 MB SSRAM at 0, data in the SRAM at 0x20000000 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 2M
}
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS
{
  .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
}
"""


def inputs_header(ref, y, real: str) -> str:
    """``inputs.h``: the recorded sequence as exact literals of ``real``."""
    def lit(v):
        v = float(np.float32(v)) if real == "float" else float(v)
        s = v.hex() + ("f" if real == "float" else "")
        return f"({s})" if s.startswith("-") else s

    n = len(ref)
    body_r = ",\n".join("    " + ", ".join(lit(v) for v in ref[i:i + 4]) for i in range(0, n, 4))
    body_y = ",\n".join("    " + ", ".join(lit(v) for v in y[i:i + 4]) for i in range(0, n, 4))
    bits = 64 if real == "double" else 32
    return (f"#ifndef NNBC_INPUTS_H\n#define NNBC_INPUTS_H\n#define NNBC_IN_N {n}\n"
            f"#define NNBC_REAL_BITS {bits}\n"
            f"static const nnbc_real nnbc_in_ref[{n}] = {{\n{body_r}\n}};\n"
            f"static const nnbc_real nnbc_in_y[{n}] = {{\n{body_y}\n}};\n#endif\n")


def _run(cmd, cwd=None, timeout=300):
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({res.returncode}): "
                           f"{(res.stderr or res.stdout).strip()[:2000]}")
    return res


def write_harness(export_dir, build_dir, ref, y, real: str) -> Path:
    """Copy the export and the harness sources into ``build_dir``."""
    b = Path(build_dir)
    b.mkdir(parents=True, exist_ok=True)
    for f in ("nnbc_ctrl.c", "nnbc_ctrl.h"):
        shutil.copyfile(Path(export_dir) / f, b / f)
    (b / "inputs.h").write_text(inputs_header(ref, y, real))
    (b / "replay.c").write_text(_MAIN_C)
    (b / "host_main.c").write_text(_HOST_C)
    (b / "target_start.c").write_text(_TARGET_C)
    (b / "mps2.ld").write_text(_LD)
    return b


def build_host(build_dir, cc: str = "cc", extra=(), name: str = "replay_host") -> Path:
    """The host build of the replay harness (:data:`nnbc.export.sil.HOST_FLAGS` plus
    ``extra``)."""
    b = Path(build_dir)
    from nnbc.export.sil import HOST_FLAGS

    _run([cc, *HOST_FLAGS, *extra, "-I.", "nnbc_ctrl.c", "replay.c", "host_main.c", "-o",
          name, "-lm"], cwd=b)
    return b / name


def run_host(build_dir, name: str = "replay_host") -> list:
    res = subprocess.run([str(Path(build_dir) / name)], capture_output=True,
                         text=True, timeout=300)
    return res.stdout.split()


def bench_host(build_dir, steps: int = 2_000_000, name: str = "replay_host") -> float:
    """ns per ``nnbc_ctrl_step`` on the host (the harness' timing loop)."""
    res = _run([str(Path(build_dir) / name), str(int(steps))])
    return float(res.stdout.strip())


def build_target(build_dir, target: str) -> dict:
    """Cross-compile for ``target``; returns the firmware path, the controller object's
    size (``arm-none-eabi-size``: text = code + constants, data, bss) and the
    ``-fstack-usage`` records of its functions."""
    cpu, _, _, _ = TARGETS[target]
    b = Path(build_dir)
    obj = f"nnbc_ctrl_{target}.o"
    _run(["arm-none-eabi-gcc", *cpu, *ARM_CFLAGS, "-fstack-usage", "-c", "nnbc_ctrl.c",
          "-o", obj], cwd=b)
    size = _run(["arm-none-eabi-size", "-A", obj], cwd=b).stdout
    sections = {}
    for line in size.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    code = sum(v for k, v in sections.items() if k.startswith(".text"))
    rodata = sum(v for k, v in sections.items() if k.startswith(".rodata"))
    data = sum(v for k, v in sections.items() if k.startswith(".data"))
    bss = sum(v for k, v in sections.items() if k.startswith(".bss"))
    su = {}
    for line in (b / obj.replace(".o", ".su")).read_text().splitlines():
        m = re.match(r"\S+:\d+:\d+:(\S+)\s+(\d+)\s+(\S+)", line)
        if m:
            su[m.group(1)] = (int(m.group(2)), m.group(3))
    elf = f"replay_{target}.elf"
    # the harness and start-up (not the export) may use GNU C (the vector table)
    harness = [f for f in ARM_CFLAGS if f != "-Wpedantic"]
    _run(["arm-none-eabi-gcc", *cpu, *harness, "-nostdlib", "-nostartfiles",
          "-Wl,--gc-sections", "-T", "mps2.ld", "-I.", obj, "replay.c", "target_start.c",
          "-o", elf, "-lm", "-lc", "-lgcc"], cwd=b)
    undefined = _run(["arm-none-eabi-nm", "-u", obj], cwd=b).stdout.split()
    # sizeof(nnbc_ctrl_state) on the target: the size of a variable of the type
    (b / "probe.c").write_text('#include "nnbc_ctrl.h"\nnnbc_ctrl_state nnbc_probe;\n')
    _run(["arm-none-eabi-gcc", *cpu, *ARM_CFLAGS, "-fno-common", "-c", "probe.c", "-o",
          "probe.o"], cwd=b)
    nm = _run(["arm-none-eabi-nm", "-S", "probe.o"], cwd=b).stdout.split()
    state_bytes = int(nm[nm.index("nnbc_probe") - 2], 16)
    return {"elf": b / elf, "code_bytes": code, "rodata_bytes": rodata,
            "data_bytes": data, "bss_bytes": bss, "stack_usage": su,
            # no recursion and a call depth <= 3: the sum of every frame bounds the stack
            "stack_bound_bytes": sum(v[0] for v in su.values()),
            "undefined_symbols": [u for u in undefined if u not in ("U",)],
            "state_bytes": state_bytes}


def run_qemu(elf, target: str, timeout: float = 600) -> list:
    """Run the firmware under ``qemu-system-arm`` (semihosting output to a file beside
    it); returns the output lines."""
    _, machine, cpu, _ = TARGETS[target]
    out = Path(str(elf) + ".out")
    if out.exists():
        out.unlink()
    cmd = ["qemu-system-arm", "-M", machine, "-cpu", cpu, "-nographic", "-monitor", "none",
           "-serial", "none", "-chardev", f"file,id=semi,path={out}",
           "-semihosting-config", "enable=on,target=native,chardev=semi",
           "-kernel", str(elf)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                         stdin=subprocess.DEVNULL)
    if res.returncode != 0 or not out.exists():
        raise RuntimeError(f"{' '.join(cmd)} failed ({res.returncode}): "
                           f"{res.stderr.strip()[:2000]}")
    return out.read_text().split()
