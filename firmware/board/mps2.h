/*
 * mps2.h - the peripherals of QEMU's mps2-an385 / mps2-an386 (and the real AN385/AN386
 * FPGA images) that the trigger application uses. Addresses and IRQ numbers as QEMU 7.2's
 * hw/arm/mps2.c wires them; register layouts from the CMSDK and MPS2 FPGA documentation.
 */
#ifndef PSMEID_MPS2_H
#define PSMEID_MPS2_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* System clock of the FPGA images: every APB peripheral counts at 25 MHz. */
#define MPS2_PCLK_HZ 25000000u

/* CMSDK APB timer 0 (IRQ 8): counts VALUE down at PCLK, interrupt + reload at 0. */
#define TIMER0_BASE 0x40000000u
#define TIMER0_CTRL REG32(TIMER0_BASE + 0x00u)      /* bit0 enable, bit3 interrupt enable */
#define TIMER0_VALUE REG32(TIMER0_BASE + 0x04u)
#define TIMER0_RELOAD REG32(TIMER0_BASE + 0x08u)
#define TIMER0_INTSTATUS REG32(TIMER0_BASE + 0x0Cu) /* read: pending; write 1: clear */
#define TIMER0_IRQ 8u

/* CMSDK APB UART 0 (RX IRQ 0, TX IRQ 1): one-byte holding registers. */
#define UART0_BASE 0x40004000u
#define UART0_DATA REG32(UART0_BASE + 0x00u)
#define UART0_STATE REG32(UART0_BASE + 0x04u) /* bit0 TX full, bit1 RX full, 2/3 overruns */
#define UART0_CTRL REG32(UART0_BASE + 0x08u)  /* bit0 TX en, bit1 RX en, bit3 RX int en */
#define UART0_INTSTATUS REG32(UART0_BASE + 0x0Cu)
#define UART0_BAUDDIV REG32(UART0_BASE + 0x10u)
#define UART0_RX_IRQ 0u

/* CMSDK APB watchdog (NMI on the first expiry, reset on the second when RESEN). */
#define WDOG_BASE 0x40008000u
#define WDOG_LOAD REG32(WDOG_BASE + 0x000u)
#define WDOG_CTRL REG32(WDOG_BASE + 0x008u) /* bit0 INTEN, bit1 RESEN */
#define WDOG_INTCLR REG32(WDOG_BASE + 0x00Cu)
#define WDOG_RIS REG32(WDOG_BASE + 0x010u)
#define WDOG_LOCK REG32(WDOG_BASE + 0xC00u)
#define WDOG_UNLOCK_KEY 0x1ACCE551u

/* MPS2 FPGA IO: LED0 register, two user LEDs (bits 0 and 1), read back as written. */
#define FPGAIO_LED0 REG32(0x40028000u)

/* Cortex-M system registers. */
#define NVIC_ISER0 REG32(0xE000E100u)
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))
#define SCB_CPACR REG32(0xE000ED88u)

#endif /* PSMEID_MPS2_H */
