"""The fixed parts of an exported C folder (filled in by :mod:`wmrtrack.export.c`)."""

HEADER = r"""/* wmrtrack_controller.h: the controller of {scenario}, exported by wmrtrack {version}.
 *
 * Generated from the components' own Python source; do not edit (export again).
 * C99; no malloc, no global state, no stdio; reentrant: each wmr_controller is
 * independent of every other.  Compile with -std=c99 -ffp-contract=off and
 * without -ffast-math (see README.md).
 */
#ifndef WMRTRACK_CONTROLLER_H
#define WMRTRACK_CONTROLLER_H

#include <float.h>
#include <stddef.h>

#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0
#error "wmrtrack_controller: needs FLT_EVAL_METHOD == 0 (double arithmetic evaluated in double; on 32-bit x86 use -msse2 -mfpmath=sse)"
#endif
#if defined(__FAST_MATH__)
#error "wmrtrack_controller: do not compile with -ffast-math (the results would not be the engine's)"
#endif

#ifdef __cplusplus
extern "C" {{
#endif

/* the outputs of the last update (wmr_controller.out) */
{out_macros}

/* the velocity law's state (wmr_controller.Z) */
{z_macros}

/* One controller.  Its fields are the engine's: ref (the reference at the last
 * update: x_d, y_d, theta_d, v_d, omega_d, v_d', omega_d', cos, sin theta_d), H
 * (the held outputs), Z (the velocity law's state), out (the outputs above). */
typedef struct wmr_controller {{
    double ref[{ref_width}];
    double H[6];
    double Z[{z_width}];
    double out[{out_width}];{path_fields}
}} wmr_controller;
{path_api}
#define WMR_DT {dt} /* [s] the engine's step, by which the integrals advance between updates */
#define WMR_PERIOD {period} /* [s] the control period the controller is designed for */

/* Set up c (its state as after wmr_reset). */
void wmr_init(wmr_controller *c);

/* Back to the start: integrals zero, nothing held. */
void wmr_reset(wmr_controller *c);

/* One control update at t [s] (since the start of the reference; t must not go
 * back) from the measured pose x, y [m], theta [rad] and velocities v [m/s],
 * omega [rad/s]; writes the wheel torques tau_l, tau_r [N m] (apply them until
 * the next call, one call per WMR_PERIOD).  Returns 0, or the steering law's
 * status code (nonzero: the law is undefined at this pose, the torques are not
 * meaningful). */
int wmr_step(wmr_controller *c, double t, double x, double y, double theta, double v,
             double omega, double *tau_l, double *tau_r);

/* sizeof(wmr_controller), for foreign-function interfaces. */
size_t wmr_size(void);

#ifdef __cplusplus
}}
#endif

#endif /* WMRTRACK_CONTROLLER_H */
"""

SOURCE = r"""/* wmrtrack_controller.c: the controller of {scenario}, exported by wmrtrack {version}.
 *
 * Generated from the components' own Python source; do not edit (export again).
 * Components: {components}.
 * Reference: {reference}.
 * {math_note}
 */
#include "wmrtrack_controller.h"

#include <math.h>
#include <stdint.h>

/* ---- helpers with numba's semantics ---- */
{helpers}

/* ---- parameter tables (one row each, the engine's layouts) ---- */
{tables}

/* ---- reference data ---- */
{ref_data}

/* ---- translated functions ---- */
{functions}

/* ---- the API ---- */
void wmr_reset(wmr_controller *c)
{{
    int k;
    for (k = 0; k < {ref_width}; k++) c->ref[k] = 0.0;
    for (k = 0; k < 6; k++) c->H[k] = 0.0;
    for (k = 0; k < {z_width}; k++) c->Z[k] = 0.0;
    for (k = 0; k < {out_width}; k++) c->out[k] = 0.0;
    c->Z[WMR_Z_DT] = WMR_DT;{path_reset}
}}

void wmr_init(wmr_controller *c)
{{
{path_init}    wmr_reset(c);
}}

size_t wmr_size(void)
{{
    return sizeof(wmr_controller);
}}

int wmr_step(wmr_controller *c, double t, double x, double y, double theta, double v,
             double omega, double *tau_l, double *tau_r)
{{
{ref_locals}{scratch_check}    {ref_call}
    {update}(c->ref, {ref_width}, t, x, y, theta, v, omega,
{table_args}
        &c->H[0], 1, 6, c->Z, {z_width}, c->out, {out_width}{path_args});
    *tau_l = c->out[WMR_OUT_TAU_L];
    *tau_r = c->out[WMR_OUT_TAU_R];
    return (int)c->out[WMR_OUT_CODE];
}}
"""

CHECK = r"""/* check_vectors.c: runs the controller along the vectors of vectors.h (the
 * engine's own outputs along one closed-loop run) and compares every output bit
 * for bit.  Exit status 0: all equal; else the number of vectors that differ
 * (at most 255).  No files; stdio only with -DWMR_CHECK_VERBOSE. */
#include <stdint.h>
#include <string.h>

#include "vectors.h"
#include "wmrtrack_controller.h"

#ifdef WMR_CHECK_VERBOSE
#include <stdio.h>
static uint64_t bits(double a)
{
    uint64_t x;
    memcpy(&x, &a, sizeof x);
    return x;
}
#define HI(a) ((unsigned long)(bits(a) >> 32))
#define LO(a) ((unsigned long)(bits(a) & 0xffffffffu))
#endif

static int same(double a, double b)
{
    uint64_t x, y;
    memcpy(&x, &a, sizeof x);
    memcpy(&y, &b, sizeof y);
    return x == y;
}

#ifdef WMR_SCRATCH_FROM_CALLER
static double scratch[WMR_SCRATCH]; /* the sampled law's working memory */
#endif

int main(void)
{
    wmr_controller c;
    long k, bad = 0;
    wmr_init(&c);
#ifdef WMR_SCRATCH_FROM_CALLER
    wmr_set_scratch(&c, scratch);
#endif
    for (k = 0; k < WMR_N_VECTORS; k++) {
        const double *in = wmr_vectors[k];
        double tl = 0.0, tr = 0.0;
        int code = wmr_step(&c, in[0], in[1], in[2], in[3], in[4], in[5], &tl, &tr);
        if (!same(tl, in[6]) || !same(tr, in[7]) || code != (int)in[8]) {
#ifdef WMR_CHECK_VERBOSE
            if (bad < 10)
                printf("vector %ld: tau_l %08lx%08lx tau_r %08lx%08lx code %d, expected "
                       "%08lx%08lx %08lx%08lx %d\n", k, HI(tl), LO(tl), HI(tr), LO(tr), code,
                       HI(in[6]), LO(in[6]), HI(in[7]), LO(in[7]), (int)in[8]);
#endif
            bad++;
        }
    }
#ifdef WMR_CHECK_VERBOSE
    printf("check_vectors: %ld of %ld vectors differ\n", bad, (long)WMR_N_VECTORS);
#endif
    return bad > 255 ? 255 : (int)bad;
}
"""

EXAMPLE = r"""/* example_loop.c: the controller in a fixed-rate loop.
 *
 * Replace the three functions marked PORT with your board's: a timer tick
 * every WMR_PERIOD seconds, the odometry (pose in the world frame of the
 * reference, forward speed and yaw rate), the motor torques.  As written they
 * simulate a robot standing still, so that the example builds and runs on a host.
 */
#include "wmrtrack_controller.h"

/* PORT: wait for the next tick of a timer running at 1 / WMR_PERIOD. */
static void wait_for_tick(void) {}

/* PORT: the measured pose x, y [m], theta [rad] and velocities v [m/s], omega [rad/s]. */
static void read_odometry(double *x, double *y, double *theta, double *v, double *omega)
{
    *x = {x0};
    *y = {y0};
    *theta = {theta0};
    *v = {v0};
    *omega = {omega0};
}

/* PORT: command the left and right wheel torques [N m] (held until the next call). */
static void apply_torques(double tau_l, double tau_r)
{
    (void)tau_l;
    (void)tau_r;
}

#ifdef WMR_SCRATCH_FROM_CALLER
static double scratch[WMR_SCRATCH]; /* the sampled law's working memory */
#endif

int main(void)
{
    wmr_controller ctl;
    long k;
    wmr_init(&ctl);
#ifdef WMR_SCRATCH_FROM_CALLER
    wmr_set_scratch(&ctl, scratch);
#endif
    for (k = 0; k < 1000; k++) {
        double x, y, theta, v, omega, tau_l, tau_r;
        double t = (double)k * WMR_PERIOD; /* time since the start of the reference */
        wait_for_tick();
        read_odometry(&x, &y, &theta, &v, &omega);
        if (wmr_step(&ctl, t, x, y, theta, v, omega, &tau_l, &tau_r) != 0) {
            apply_torques(0.0, 0.0); /* singular pose: the law is undefined here */
            continue;
        }
        apply_torques(tau_l, tau_r);
    }
    return 0;
}
"""

MAKEFILE = r"""# Makefile of the exported controller (wmrtrack {version}).
# The flags that keep the engine's bits: C99, no contraction into FMA, no fast-math.
CC ?= cc
CFLAGS ?= -O2
WMR_CFLAGS = -std=c99 -ffp-contract=off -fno-fast-math -Wall -Wextra -Werror -pedantic
LDLIBS = -lm

all: check_vectors example_loop libwmrtrack_controller.a

wmrtrack_controller.o: wmrtrack_controller.c wmrtrack_controller.h
	$(CC) $(WMR_CFLAGS) $(CFLAGS) -c wmrtrack_controller.c -o $@

libwmrtrack_controller.a: wmrtrack_controller.o
	$(AR) rcs $@ wmrtrack_controller.o

check_vectors: check_vectors.c vectors.h wmrtrack_controller.o
	$(CC) $(WMR_CFLAGS) $(CFLAGS) check_vectors.c wmrtrack_controller.o -o $@ $(LDLIBS)

example_loop: example_loop.c wmrtrack_controller.o
	$(CC) $(WMR_CFLAGS) $(CFLAGS) example_loop.c wmrtrack_controller.o -o $@ $(LDLIBS)

check: check_vectors
	./check_vectors && echo "check_vectors: all $(shell grep -c '^    {{' vectors.h) vectors bit-identical"

# Cortex-M4F (single-precision FPU: the doubles run in libgcc's software floating point)
M4_CC = arm-none-eabi-gcc
M4_FLAGS = -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
m4: wmrtrack_controller.c wmrtrack_controller.h
{m4_refusal}	$(M4_CC) $(M4_FLAGS) $(WMR_CFLAGS) -O2 -c wmrtrack_controller.c -o wmrtrack_controller.m4.o
	arm-none-eabi-size wmrtrack_controller.m4.o

# check_vectors on an emulated Cortex-M4 (qemu's mps2-an386 board, semihosting for the exit status)
check_vectors.m4.elf: check_vectors.c vectors.h wmrtrack_controller.c wmrtrack_controller.h m4_startup.c m4_mps2_an386.ld
{m4_refusal}	$(M4_CC) $(M4_FLAGS) -std=c99 -O2 -ffp-contract=off -ffunction-sections -fdata-sections --specs=rdimon.specs -nostartfiles -T m4_mps2_an386.ld -Wl,--gc-sections m4_startup.c check_vectors.c wmrtrack_controller.c -lm -o $@

check-m4: check_vectors.m4.elf
	qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none -semihosting-config enable=on,target=native -kernel check_vectors.m4.elf && echo "check_vectors (Cortex-M4, qemu): all bit-identical"

# Linux on ARM (static, run by qemu-user)
check-armhf:
	arm-linux-gnueabihf-gcc $(WMR_CFLAGS) -O2 -static check_vectors.c wmrtrack_controller.c -o check_vectors.armhf -lm
	qemu-arm ./check_vectors.armhf && echo "check_vectors (armhf, qemu): all bit-identical"

check-aarch64:
	aarch64-linux-gnu-gcc $(WMR_CFLAGS) -O2 -static check_vectors.c wmrtrack_controller.c -o check_vectors.aarch64 -lm
	qemu-aarch64 ./check_vectors.aarch64 && echo "check_vectors (aarch64, qemu): all bit-identical"

clean:
	rm -f *.o *.a *.elf check_vectors example_loop check_vectors.armhf check_vectors.aarch64

.PHONY: all check m4 check-m4 check-armhf check-aarch64 clean
"""

README = r"""# The controller of `{scenario}`, in C99

Exported by `wmrtrack export c` (wmrtrack {version}) from the components' own
Python source: {components}; reference: {reference}.
Do not edit these files: change the scenario or the law and export again.

## Files

| file | |
|---|---|
| `wmrtrack_controller.h`, `.c` | the controller: reference at t, steering law, velocity law with its state, actuator limits, gains as constants |
| `example_loop.c` | a fixed-rate loop: read odometry, `wmr_step`, apply torques (three `PORT` functions to fill in) |
| `vectors.h`, `vectors.csv` | {n_vectors} inputs and the engine's outputs along one closed-loop run (hex floats in `vectors.h`) |
| `check_vectors.c` | runs the controller along the vectors and compares the bits; exit status 0 when all are equal |
| `Makefile` | `make` builds all, `make check` runs the check; `make m4` builds for a Cortex-M4F; `make check-armhf`, `check-aarch64`, `check-m4` run the check under qemu |
| `m4_startup.c`, `m4_mps2_an386.ld` | a minimal start and memory map for `check_vectors` on qemu's Cortex-M4 board (mps2-an386) |

## API

```c
#include "wmrtrack_controller.h"

wmr_controller c;            /* all its state: no malloc, no globals, reentrant */
wmr_init(&c);                /* or wmr_reset(&c) to start over */
int code = wmr_step(&c, t, x, y, theta, v, omega, &tau_l, &tau_r);
```

Call `wmr_step` once per control period (`WMR_PERIOD` = {period} s) with the
time since the start of the reference `t` [s] (never going back), the measured
pose `x`, `y` [m], `theta` [rad] (world frame, theta continuous or wrapped)
and velocities `v` [m/s], `omega` [rad/s]; apply `tau_l`, `tau_r` [N m] until
the next call.  A nonzero `code` is the steering law's status: it is undefined
at this pose (Eq 7 at cos(theta) = 0) and the torques are not meaningful.
The law's integrals advance between calls as the engine's do (RK4 of the held
rate per `WMR_DT` = {dt} s when the time since the last call is a whole number
of `WMR_DT`, else linearly).  `c.out[WMR_OUT_*]` holds the last update's
commands, sliding variables and errors.{path_note}

## Required flags

`-std=c99 -ffp-contract=off`, and never `-ffast-math` (the header refuses it,
and refuses `FLT_EVAL_METHOD != 0`).  GCC ignores `#pragma STDC FP_CONTRACT`,
and defaults to `-ffp-contract=fast` in its GNU modes: without the flag it
fuses multiplies and adds into FMA instructions on targets that have them, and
the bits are no longer the engine's.  Link with `-lm`.

With these flags the torques are the engine's bit for bit on any IEEE-754
double-precision target (x86-64, armhf, aarch64, Cortex-M with software
double).  `make check` (or `check_vectors` run on the target) proves it there.
"""


M4_STARTUP = r"""/* startup_m4.c: a minimal Cortex-M4F start for check_vectors on qemu's mps2-an386
 * (semihosting through newlib's rdimon): FPU on, .bss zeroed, main, exit. */
#include <stdint.h>
#include <stdlib.h>

extern int main(void);
extern void initialise_monitor_handles(void);
extern uint32_t __bss_start__, __bss_end__, __stack;

void Reset_Handler(void);
void _init(void) {}
void _fini(void) {}
static void Fault_Handler(void) { exit(254); }

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&__stack), Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler,
    Fault_Handler};

void Reset_Handler(void)
{
    uint32_t *p;
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10, CP11 full access */
    __asm volatile("dsb\n\tisb");
    for (p = &__bss_start__; p < &__bss_end__; p++) *p = 0;
    initialise_monitor_handles();
    exit(main());
}
"""

M4_LD = r"""/* mps2_an386.ld: code in ZBT SSRAM1 at 0, data and stack in SSRAM2/3 at 0x20000000 */
ENTRY(Reset_Handler)
MEMORY
{
    CODE (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
SECTIONS
{
    .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) KEEP(*(.init)) KEEP(*(.fini)) . = ALIGN(8); } > CODE
    .ARM.exidx : { *(.ARM.exidx*) } > CODE
    .init_array : { __init_array_start = .; KEEP(*(.init_array*)) __init_array_end = .; } > CODE
    .fini_array : { __fini_array_start = .; KEEP(*(.fini_array*)) __fini_array_end = .; } > CODE
    .preinit_array : { __preinit_array_start = .; KEEP(*(.preinit_array*)) __preinit_array_end = .; } > CODE
    .data : { *(.data*) . = ALIGN(8); } > RAM
    .bss (NOLOAD) : { __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(8); __bss_end__ = .; } > RAM
    end = .; _end = .; __end__ = .;
    __stack = ORIGIN(RAM) + LENGTH(RAM);
}
"""
