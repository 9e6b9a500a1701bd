"""C text of the cross harness: bare-metal startup and linker script for the MPS2
boards, the QEMU instruction-counting plugin, and the manoeuvre main."""
from __future__ import annotations

# Cortex-M startup: vector table (initial SP, reset), FPU on (CPACR CP10/CP11 full
# access) before any floating-point instruction, .bss zeroed, newlib's semihosting
# (rdimon) set up, main, exit through semihosting (QEMU then exits with main's status).
STARTUP_C = r"""
#include <stdint.h>
#include <stdlib.h>
extern int main(void);
extern void initialise_monitor_handles(void);
extern uint32_t __bss_start__, __bss_end__, __stack_top__;
void mg_reset(void);
static void mg_hang(void) { for (;;) { } }
__attribute__((section(".vectors"), used))
const uintptr_t mg_vectors[16] = {
    (uintptr_t)&__stack_top__, (uintptr_t)mg_reset, (uintptr_t)mg_hang, (uintptr_t)mg_hang,
    (uintptr_t)mg_hang, (uintptr_t)mg_hang, (uintptr_t)mg_hang, 0, 0, 0, 0,
    (uintptr_t)mg_hang, (uintptr_t)mg_hang, 0, (uintptr_t)mg_hang, (uintptr_t)mg_hang};
void mg_reset(void) {
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
    uint32_t *p;
    *cpacr |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (p = &__bss_start__; p < &__bss_end__; ++p) *p = 0;
    initialise_monitor_handles();
    exit(main());
}
"""

# Everything is loaded where it runs (QEMU's ELF loader writes every segment): code and
# constants in SSRAM1 at 0, data, bss, heap and stack in SSRAM2/3 at 0x20000000.
LINKER_LD = r"""
MEMORY {
  CODE (rx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
ENTRY(mg_reset)
SECTIONS {
  .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(8); } > CODE
  .ARM.exidx : { *(.ARM.exidx*) } > CODE
  .data : { *(.data*) . = ALIGN(8); } > RAM
  .bss (NOLOAD) : { __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(8); __bss_end__ = .; } > RAM
  end = .; _end = .; __end__ = .;
  __stack_top__ = ORIGIN(RAM) + LENGTH(RAM);
  __heap_limit = __stack_top__ - 0x10000;
}
"""

# A QEMU TCG plugin (plugin API 1, QEMU 7): counts executed guest instructions (an inline
# add of each translation block's instruction count when the block runs) and writes the
# count each time the block at `marker` (the harness' mg_mark) starts, one per line, to
# `out`. Deterministic and independent of host speed; blocks end at every branch, so the
# count is exact for code without interrupts or faults (the harness has none).
PLUGIN_C = r"""
#include <inttypes.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t qemu_info_t;
struct qemu_plugin_tb;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS, QEMU_PLUGIN_CB_R_REGS, QEMU_PLUGIN_CB_RW_REGS };
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 };
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *tb, qemu_plugin_vcpu_udata_cb_t cb,
                                          enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *tb, enum qemu_plugin_op op,
                                              void *ptr, uint64_t imm);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *tb);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);

__attribute__((visibility("default"))) int qemu_plugin_version = 1;
static uint64_t insns, marker;
static FILE *out;

static void at_marker(unsigned int vcpu, void *u) {
    (void)vcpu; (void)u;
    fprintf(out, "%" PRIu64 "\n", insns);
}
static void on_tb(qemu_plugin_id_t id, struct qemu_plugin_tb *tb) {
    (void)id;
    if (qemu_plugin_tb_vaddr(tb) == marker)
        qemu_plugin_register_vcpu_tb_exec_cb(tb, at_marker, QEMU_PLUGIN_CB_NO_REGS, NULL);
    qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &insns,
                                             qemu_plugin_tb_n_insns(tb));
}
static void at_exit(qemu_plugin_id_t id, void *u) {
    (void)id; (void)u;
    fprintf(out, "total %" PRIu64 "\n", insns);
    fclose(out);
}
__attribute__((visibility("default")))
int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv) {
    const char *path = NULL;
    int i;
    (void)info;
    for (i = 0; i < argc; ++i) {
        if (!strncmp(argv[i], "marker=", 7)) marker = strtoull(argv[i] + 7, NULL, 0);
        else if (!strncmp(argv[i], "out=", 4)) path = argv[i] + 4;
    }
    if (!path || !marker || !(out = fopen(path, "w"))) return -1;
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
"""

# The manoeuvre on the target: the feedforward alone, one step per sample with mg_mark()
# between steps (the instruction counter's marks), then the whole closed loop
# (mg_simulate: the feedforward inside the PD loop around the simulated plant). Prints
# tau_ff and the plant's tip per sample, with enough digits to round-trip the real type.
MAIN_C = r"""
#include <stdio.h>
#include <string.h>
#include "mg_sim.h"
#include MG_H_MODEL_HEADER
#include "mg_h_data.h"

static mg_real rw[MG_H_RW];
static mg_int iw[MG_H_IW];
static mg_real tau_ff[MG_H_K * MG_H_N], th_d[MG_H_K * MG_H_N], thd_d[MG_H_K * MG_H_N];
static mg_real p_ff[MG_H_K * MG_H_NO], tau[MG_H_K * MG_H_N], p_tip[MG_H_K * MG_H_NO];
static mg_real q[MG_H_K * MG_H_NQ];
static mg_ff_state st;

__attribute__((noinline)) void mg_mark(void) { __asm__ volatile("" ::: "memory"); }

static void row(const char *tag, long k, const mg_real *x, int n) {
    int i;
    printf("%s %ld", tag, k);
    for (i = 0; i < n; ++i) printf(" %.*g", MG_H_DIGITS, (double)x[i]);
    printf("\n");
}

int main(void) {
    const mg_model *m = &MG_H_MODEL;
    const mg_ff_method *ff = mg_ff_find(MG_H_METHOD);
    mg_ff_args a = mg_ff_defaults();
    mg_loop_params lp;
    mg_worksize ws;
    long k, done = 0;
    int s;
    if (!ff) { printf("ERROR no method %s\n", MG_H_METHOD); return 3; }
    MG_H_SET_ARGS(a);
    ws = ff->work_size(m);
    if (ws.n_real > MG_H_RW || ws.n_int > MG_H_IW) { printf("ERROR work\n"); return 3; }
    s = ff->init(&st, m, &a, mg_h_theta0, rw, MG_H_RW, iw, MG_H_IW);
    if (s) { printf("ERROR init %d\n", s); return 4; }
    for (k = 0; k < MG_H_K; ++k) {
        mg_mark();
        s = ff->step(&st, mg_h_p + k * MG_H_NO, mg_h_pd + k * MG_H_NO, mg_h_pdd + k * MG_H_NO,
                     tau_ff + k * MG_H_N, th_d + k * MG_H_N, thd_d + k * MG_H_N,
                     p_ff + k * MG_H_NO);
        if (s) { printf("ERROR step %ld %d\n", k, s); return 5; }
    }
    mg_mark();
    for (k = 0; k < MG_H_K; ++k) row("F", k, tau_ff + k * MG_H_N, MG_H_N);
    if (MG_H_LOOP) {
        ws = mg_sim_work_size(m);
        if (ws.n_real > MG_H_RW || ws.n_int > MG_H_IW) { printf("ERROR simwork\n"); return 3; }
        lp.Kp = mg_h_kp; lp.Kd = mg_h_kd; lp.Ts = MG_H_TS; lp.tau_max = 0; lp.quantum = 0;
        lp.noise = 0; lp.seed = 0; lp.friction = NULL; lp.bandwidth = 0; lp.delay = 0;
        s = mg_simulate(m, ff, &a, &lp, mg_h_theta0, MG_H_K, mg_h_p, mg_h_pd, mg_h_pdd, tau_ff,
                        th_d, thd_d, p_ff, tau, p_tip, q, &done, rw, MG_H_RW, iw, MG_H_IW);
        if (s) { printf("ERROR simulate %ld %d\n", done, s); return 6; }
        for (k = 0; k < MG_H_K; ++k) row("P", k, p_tip + k * MG_H_NO, MG_H_NO);
    }
    printf("DONE\n");
    return 0;
}
"""

# The static equilibrium (mg_equil.h) at each of MG_E_K joint configurations in the
# build's real type: per configuration "E k status iterations q... tau..." (q and tau as
# they are after the call: on error the sentinel 7 the program filled them with).
EQUIL_C = r"""
#include <stdio.h>
#include "mg_equil.h"
#include MG_H_MODEL_HEADER
#include "mg_e_data.h"

static mg_real rw[MG_E_RW];
static mg_int iw[MG_E_IW];

int main(void) {
    const mg_model *m = &MG_H_MODEL;
    mg_worksize ws = mg_equilibrium_work_size(m);
    mg_real q[MG_E_NQ], tau[MG_E_N];
    long k;
    int i, s, it;
    if (ws.n_real > MG_E_RW || ws.n_int > MG_E_IW) { printf("ERROR work\n"); return 3; }
    for (k = 0; k < MG_E_K; ++k) {
        for (i = 0; i < MG_E_NQ; ++i) q[i] = MG_R(7.0);
        for (i = 0; i < MG_E_N; ++i) tau[i] = MG_R(7.0);
        it = -1;
        s = mg_equilibrium(m, mg_e_theta + k * MG_E_N, q, tau, &it, rw, MG_E_RW, iw, MG_E_IW);
        printf("E %ld %d %d", k, s, it);
        for (i = 0; i < MG_E_NQ; ++i) printf(" %.*g", MG_H_DIGITS, (double)q[i]);
        for (i = 0; i < MG_E_N; ++i) printf(" %.*g", MG_H_DIGITS, (double)tau[i]);
        printf("\n");
    }
    printf("DONE\n");
    return 0;
}
"""
