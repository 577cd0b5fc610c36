/*
 * startup.c - Cortex-M3/M4 start-up for mps2-an385 / mps2-an386 without any C library:
 * vector table, Reset_Handler (FPU on via CPACR when built hard-float, .data copied from
 * flash, .bss cleared, then main()), fault handlers, semihosting calls, and the four
 * functions a freestanding gcc may emit calls to (memcpy, memmove, memset, memcmp).
 *
 * Every CPU fault (HardFault, MemManage, BusFault, UsageFault) and every unexpected
 * interrupt goes to board_fault() (app.c): release output off, fault flag on, reported; in
 * QEMU test runs the run then ends through semihosting with status 70. Without that flag
 * the handler waits for the watchdog.
 */
#include <stddef.h>
#include <stdint.h>

#include "job.h"
#include "semihost.h"

/* Linker-script symbols (mps2.ld). */
extern uint32_t __stack;
extern uint32_t __data_load__;
extern uint32_t __data_start__;
extern uint32_t __data_end__;
extern uint32_t __bss_start__;
extern uint32_t __bss_end__;

int main(void);
void board_fault(uint32_t why);
void NMI_Handler(void);
void TIMER0_Handler(void);
void UART0RX_Handler(void);
void Reset_Handler(void) __attribute__((noreturn));
void Fault_Handler(void) __attribute__((noreturn));

#ifndef BOARD_NO_SEMIHOSTING
/* ARM semihosting call: `bkpt 0xab` with the operation in r0 and its argument in r1. */
static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_write0(const char *text)
{
    (void)semihost(0x04u, text); /* SYS_WRITE0 */
}

void semihost_write_file(const char *name, const void *data, uint32_t size)
{
    uint32_t len = 0u;
    uint32_t open_args[3];
    uint32_t fh;
    while (name[len] != '\0') {
        ++len;
    }
    open_args[0] = (uint32_t)(uintptr_t)name;
    open_args[1] = 5u; /* "wb" */
    open_args[2] = len;
    fh = semihost(0x01u, open_args); /* SYS_OPEN */
    if (fh != 0xFFFFFFFFu) {
        const uint32_t write_args[3] = {fh, (uint32_t)(uintptr_t)data, size};
        (void)semihost(0x05u, write_args); /* SYS_WRITE */
        (void)semihost(0x02u, &fh);        /* SYS_CLOSE */
    }
}

void semihost_exit(uint32_t status)
{
    const uint32_t block[2] = {0x20026u, status}; /* ADP_Stopped_ApplicationExit */
    (void)semihost(0x20u, block);                 /* SYS_EXIT_EXTENDED */
    for (;;) {
    }
}
#else
void semihost_write0(const char *text)
{
    (void)text;
}
void semihost_write_file(const char *name, const void *data, uint32_t size)
{
    (void)name;
    (void)data;
    (void)size;
}
void semihost_exit(uint32_t status)
{
    (void)status;
}
#endif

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
        for (dst = &__bss_start__; dst < &__bss_end__; ++dst) {
            *dst = 0u;
        }
    }
    (void)main();
    for (;;) {
    }
}

void Fault_Handler(void)
{
    board_fault(BOARD_CPU_FAULT);
    for (;;) {
        /* no debugger: the watchdog (not kicked any more) resets the board */
    }
}

void *memcpy(void *dst, const void *src, size_t n)
{
    unsigned char *d = dst;
    const unsigned char *s = src;
    while (n-- != 0u) {
        *d++ = *s++;
    }
    return dst;
}

void *memmove(void *dst, const void *src, size_t n)
{
    unsigned char *d = dst;
    const unsigned char *s = src;
    if (d < s) {
        while (n-- != 0u) {
            *d++ = *s++;
        }
    } else {
        while (n-- != 0u) {
            d[n] = s[n];
        }
    }
    return dst;
}

void *memset(void *dst, int c, size_t n)
{
    unsigned char *d = dst;
    while (n-- != 0u) {
        *d++ = (unsigned char)c;
    }
    return dst;
}

int memcmp(const void *a, const void *b, size_t n)
{
    const unsigned char *x = a;
    const unsigned char *y = b;
    for (; n != 0u; --n, ++x, ++y) {
        if (*x != *y) {
            return *x < *y ? -1 : 1;
        }
    }
    return 0;
}

/* 16 system exceptions + 32 external interrupts; IRQ 0 UART0 RX, IRQ 8 timer 0. */
typedef void (*vector_t)(void);
__attribute__((section(".vectors"), used)) const vector_t vector_table[48] = {
    [0] = (vector_t)&__stack,
    [1] = Reset_Handler,
    [2] = NMI_Handler,
    [3 ... 6] = Fault_Handler, /* HardFault, MemManage, BusFault, UsageFault */
    [11] = Fault_Handler,      /* SVCall */
    [14 ... 15] = Fault_Handler,
    [16 + 0] = UART0RX_Handler,
    [16 + 1 ... 16 + 7] = Fault_Handler,
    [16 + 8] = TIMER0_Handler,
    [16 + 9 ... 47] = Fault_Handler,
};
