# Build the trigger firmware: host shared library (ctypes) and the Cortex-M application
# images for QEMU's mps2 boards. Outputs go under $(BUILD) (default ../build/firmware).
#
#   make -C firmware               all: host library + mps2-an385 + mps2-an386 images
#   make -C firmware host          $(BUILD)/host/libtrigger.so (trigger.c + host_batch.c)
#   make -C firmware an385         $(BUILD)/mps2-an385/trigger.elf  (Cortex-M3, soft float ABI)
#   make -C firmware an386         $(BUILD)/mps2-an386/trigger.elf  (Cortex-M4F, hard float ABI)
#   make -C firmware size          arm-none-eabi-size of both images and of trigger.o
#   make -C firmware clean
# Running needs a job image (psmeid firmware stream|pil|measure write one): see docs/firmware.md.
BUILD   ?= ../build/firmware
CROSS   ?= arm-none-eabi-
HOSTCC  ?= gcc

WARN      := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wdouble-promotion
# The board code (vector table ranges, inline asm) is GNU C; the trigger core is strict C99.
BOARDWARN := -std=gnu99 -Wall -Wextra -Werror -Wshadow
# No -ffast-math anywhere: the detector relies on IEEE NaN/inf semantics.
COMMON    := -O2 -ffp-contract=off -fno-fast-math
HOSTFLAGS := $(WARN) $(COMMON) -fPIC -shared
M3FLAGS   := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
M4FLAGS   := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CROSSFLAGS = $(COMMON) -ffunction-sections -fdata-sections -g
# No C library, no start files: startup.c is the whole runtime (no heap can link).
LDFLAGS   := -T board/mps2.ld -nostdlib -nostartfiles -Wl,--gc-sections -lgcc

# The board code is its own libc: no library calls invented from its loops (strlen, memcpy).
FREESTANDING := -ffreestanding -fno-tree-loop-distribute-patterns

CORE    := trigger.c trigger.h
BOARD   := board/startup.c board/app.c board/mps2.h board/job.h board/semihost.h board/mps2.ld

.PHONY: all host an385 an386 size clean
all: host an385 an386
host: $(BUILD)/host/libtrigger.so
an385: $(BUILD)/mps2-an385/trigger.elf
an386: $(BUILD)/mps2-an386/trigger.elf

$(BUILD)/host/libtrigger.so: $(CORE) host_batch.c Makefile
	@mkdir -p $(@D)
	$(HOSTCC) $(HOSTFLAGS) -o $@.tmp trigger.c host_batch.c && mv $@.tmp $@

# $(1) board dir, $(2) CPU flags
define cross_image
$(BUILD)/$(1)/trigger.o: $(CORE) Makefile
	@mkdir -p $$(@D)
	$(CROSS)gcc $(2) $(WARN) $$(CROSSFLAGS) -c -o $$@ trigger.c
$(BUILD)/$(1)/trigger.elf: $(BUILD)/$(1)/trigger.o $(BOARD) trigger.h Makefile
	$(CROSS)gcc $(2) $(BOARDWARN) $$(CROSSFLAGS) $(FREESTANDING) -Wl,-Map=$(BUILD)/$(1)/trigger.map \
	    -o $$@.tmp board/startup.c board/app.c $(BUILD)/$(1)/trigger.o $(LDFLAGS) && mv $$@.tmp $$@
endef
$(eval $(call cross_image,mps2-an385,$(M3FLAGS)))
$(eval $(call cross_image,mps2-an386,$(M4FLAGS)))

size: an385 an386
	$(CROSS)size $(BUILD)/mps2-an385/trigger.o $(BUILD)/mps2-an385/trigger.elf \
	    $(BUILD)/mps2-an386/trigger.o $(BUILD)/mps2-an386/trigger.elf

clean:
	rm -rf $(BUILD)
