/* bench_export_c_m4.c: instructions per wmr_step on an emulated Cortex-M4F.
 *
 * Build it with an exported folder (its m4_startup.c, m4_mps2_an386.ld) and run it
 * under qemu with -icount shift=0 (one instruction = 1 ns of virtual time), so that
 * SysTick, clocked at the board's 25 MHz, counts one tick per 40 instructions (the
 * "spin" loop of 10 instructions per iteration calibrates it):
 *
 *   arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -std=c99 -O2 \
 *       -ffp-contract=off --specs=rdimon.specs -nostartfiles -T DIR/m4_mps2_an386.ld -I DIR \
 *       DIR/m4_startup.c benchmarks/bench_export_c_m4.c DIR/wmrtrack_controller.c -lm -o b.elf
 *   qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none -icount shift=0 \
 *       -semihosting-config enable=on,target=native -kernel b.elf
 *
 * Instructions are not cycles: multiply by the core's CPI (about 1.2-1.5 for this code).
 */
#include <stdint.h>
#include <stdio.h>
#include "vectors.h"
#include "wmrtrack_controller.h"
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static uint32_t ticks(void (*f)(long), long n)
{
    uint32_t a, b;
    SYST_RVR = 0xFFFFFFu; SYST_CVR = 0; SYST_CSR = 5u;
    a = SYST_CVR; f(n); b = SYST_CVR;
    return (a - b) & 0xFFFFFFu;
}
static void spin(long n) { long k; for (k = 0; k < n; k++) __asm volatile("nop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop"); }
static wmr_controller c;
static void steps(long n)
{
    long k; double tl, tr;
    for (k = 0; k < n; k++) {
        const double *in = wmr_vectors[k % WMR_N_VECTORS];
        wmr_step(&c, (double)k * WMR_PERIOD, in[1], in[2], in[3], in[4], in[5], &tl, &tr);
    }
}
int main(void)
{
    uint32_t t_spin = ticks(spin, 100000), t_step;
    wmr_init(&c);
    t_step = ticks(steps, 200);
    printf("spin: %lu ticks for 10^6 instructions; 200 steps: %lu ticks, %lu instructions per "
           "wmr_step\n", (unsigned long)t_spin, (unsigned long)t_step,
           (unsigned long)((double)t_step * (1e6 / (double)t_spin) / 200.0));
    return 0;
}
