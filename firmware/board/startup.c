/*
 * startup.c - minimal Cortex-M3/M4 start-up for QEMU's mps2-an385 / mps2-an386 (and any
 * Cortex-M whose flash is at 0x00000000): vector table, reset handler, fault handler.
 *
 * Debian's newlib has no Cortex-M start-up code. Reset_Handler enables the FPU when the
 * build uses one (CPACR, before any floating-point instruction), copies .data from flash to
 * RAM, then enters newlib's rdimon crt0 `_start`, which clears .bss, sets up semihosting
 * stdio and argv, calls main() and exit()s with its return value (QEMU's exit status).
 * Every fault or unexpected interrupt prints its name through semihosting and exits with
 * status FAULT_EXIT_STATUS, so a crash ends QEMU instead of hanging it.
 */
#include <stdint.h>

#define FAULT_EXIT_STATUS 70

/* Linker-script symbols (mps2.ld). */
extern uint32_t __stack;
extern uint32_t __data_load__;
extern uint32_t __data_start__;
extern uint32_t __data_end__;

/* newlib rdimon crt0. */
extern void _start(void) __attribute__((noreturn));

void Reset_Handler(void) __attribute__((noreturn));
void Fault_Handler(void) __attribute__((noreturn));

/* ARM semihosting call: `bkpt 0xab` with the operation in r0 and its argument in r1. */
static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

#define SYS_WRITE0 0x04u
#define SYS_EXIT_EXTENDED 0x20u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u

static void __attribute__((noreturn)) semihost_exit(uint32_t status)
{
    const uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, status};
    semihost(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}

void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* CPACR: full access to coprocessors 10 and 11 (the FPU). */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    {
        const uint32_t *src = &__data_load__;
        uint32_t *dst = &__data_start__;
        while (dst < &__data_end__) {
            *dst++ = *src++;
        }
    }
    _start();
}

void Fault_Handler(void)
{
    /* IPSR = the exception number: 2 NMI, 3 HardFault, 4 MemManage, 5 BusFault, 6 Usage. */
    static const char *const names[] = {"?", "?", "NMI", "HardFault", "MemManage", "BusFault",
                                        "UsageFault"};
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    semihost(SYS_WRITE0, "firmware: fault: ");
    semihost(SYS_WRITE0, (ipsr & 0x1ffu) < 7u ? names[ipsr & 0x1ffu] : "interrupt");
    semihost(SYS_WRITE0, "\n");
    semihost_exit(FAULT_EXIT_STATUS);
}

/* 16 system exceptions + 32 external interrupts, every one but reset to Fault_Handler. */
typedef void (*vector_t)(void);
__attribute__((section(".vectors"), used)) const vector_t vector_table[48] = {
    (vector_t)&__stack, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler,      Fault_Handler, 0,             0,             0,
    0,                  Fault_Handler, Fault_Handler, 0,             Fault_Handler,
    Fault_Handler,      [16 ... 47] = Fault_Handler,
};
