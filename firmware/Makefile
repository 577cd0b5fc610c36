# Build the trigger firmware: host shared library (for the ctypes tests) and Cortex-M images
# for QEMU's mps2 boards. Outputs go under $(BUILD) (default ../build/firmware, gitignored).
#
#   make -C firmware               all: host library + mps2-an385 + mps2-an386 images
#   make -C firmware host          $(BUILD)/host/libtrigger.so
#   make -C firmware an385         $(BUILD)/mps2-an385/trigger.elf  (Cortex-M3, soft float)
#   make -C firmware an386         $(BUILD)/mps2-an386/trigger.elf  (Cortex-M4F, hard float)
#   make -C firmware size          arm-none-eabi-size of both images and of trigger.o
#   make -C firmware run STREAM=f.bin ARGS="0 0x40000000 2 28 2 0"   run on mps2-an385
#   make -C firmware clean
BUILD   ?= ../build/firmware
CROSS   ?= arm-none-eabi-
HOSTCC  ?= gcc
QEMU    ?= qemu-system-arm

WARN      := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wdouble-promotion
# The board harness (vector table, inline asm) is GNU C; the trigger core is strict C99.
BOARDWARN := -std=gnu99 -Wall -Wextra -Werror -Wshadow
# No -ffast-math anywhere: the detector relies on IEEE NaN/inf semantics.
COMMON    := -O2 -ffp-contract=off -fno-fast-math
HOSTFLAGS := $(WARN) $(COMMON) -fPIC -shared
M3FLAGS   := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
M4FLAGS   := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CROSSFLAGS = $(COMMON) -ffunction-sections -fdata-sections -g
LDFLAGS   := -T board/mps2.ld --specs=nano.specs --specs=rdimon.specs -Wl,--gc-sections

CORE    := trigger.c trigger.h
BOARD   := board/startup.c board/main.c board/mps2.ld

comma := ,
empty :=
space := $(empty) $(empty)
SHARGS = $(subst $(space),,$(foreach a,$(ARGS),$(comma)arg=$(a)))

.PHONY: all host an385 an386 size run clean
all: host an385 an386
host: $(BUILD)/host/libtrigger.so
an385: $(BUILD)/mps2-an385/trigger.elf
an386: $(BUILD)/mps2-an386/trigger.elf

$(BUILD)/host/libtrigger.so: $(CORE) Makefile
	@mkdir -p $(@D)
	$(HOSTCC) $(HOSTFLAGS) -o $@.tmp trigger.c && mv $@.tmp $@

# $(1) board dir, $(2) CPU flags
define cross_image
$(BUILD)/$(1)/trigger.o: $(CORE) Makefile
	@mkdir -p $$(@D)
	$(CROSS)gcc $(2) $(WARN) $$(CROSSFLAGS) -c -o $$@ trigger.c
$(BUILD)/$(1)/trigger.elf: $(BUILD)/$(1)/trigger.o $(BOARD) trigger.h Makefile
	$(CROSS)gcc $(2) $(BOARDWARN) $$(CROSSFLAGS) $(LDFLAGS) -Wl,-Map=$(BUILD)/$(1)/trigger.map \
	    -o $$@.tmp board/startup.c board/main.c $(BUILD)/$(1)/trigger.o && mv $$@.tmp $$@
endef
$(eval $(call cross_image,mps2-an385,$(M3FLAGS)))
$(eval $(call cross_image,mps2-an386,$(M4FLAGS)))

size: an385 an386
	$(CROSS)size $(BUILD)/mps2-an385/trigger.o $(BUILD)/mps2-an385/trigger.elf \
	    $(BUILD)/mps2-an386/trigger.o $(BUILD)/mps2-an386/trigger.elf

run: an385
	timeout 60 $(QEMU) -M mps2-an385 -display none -serial none -monitor none \
	    -semihosting-config enable=on,target=native,arg=trigger.elf,arg=$(STREAM)$(SHARGS) \
	    -kernel $(BUILD)/mps2-an385/trigger.elf

clean:
	rm -rf $(BUILD)
