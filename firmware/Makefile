# The STM32F042K6 firmware: `make` cross-builds build/firmware.{elf,bin,hex} with Debian's
# gcc-arm-none-eabi and prints flash and RAM use against the chip's 32 KB / 6 KB.
# `make BAUD=1000000` builds it for a 1 Mbit/s companion UART (115200 by default);
# `make SERVO_BAUD_REGISTER=1` for servos whose Baud Rate register is 1 (1 Mbit/s; 16 by default:
# 117,647 bit/s, the e-Manual's "115200").
CROSS ?= arm-none-eabi-
CC := $(CROSS)gcc
OBJCOPY := $(CROSS)objcopy
SIZE := $(CROSS)size
BAUD ?= 115200
SERVO_BAUD_REGISTER ?= 16
BUILD ?= build
# INFO's build id: the first 32 bits of the commit built from; 0 (unknown) outside a git
# checkout and when this folder's tracked files differ from that commit (an id must name what
# was built). The build is redone whenever the id or a baud rate changes (build/build_id).
GIT_ID := $(shell git rev-parse HEAD 2>/dev/null | cut -c1-8)
MODIFIED := $(shell git diff --quiet HEAD -- . 2>/dev/null || echo yes)
BUILD_ID := $(if $(and $(GIT_ID),$(if $(MODIFIED),,clean)),0x$(GIT_ID)u,0u)

CORE := core/proto.c core/dxl.c core/record.c core/board.c core/config.c
PORT := port/main.c port/startup.c port/libc.c
CFLAGS := -mcpu=cortex-m0 -mthumb -std=c11 -Os -g -ffreestanding -fno-tree-loop-distribute-patterns \
	-ffunction-sections -fdata-sections -Wall -Wextra -Wpedantic -Wconversion -Werror \
	-Icore -Iport -Iport/include -DCOMPANION_BAUD=$(BAUD)u -DSERVO_BAUD_REGISTER=$(SERVO_BAUD_REGISTER)u \
	-DFIRMWARE_BUILD_ID=$(BUILD_ID)
LDFLAGS := -nostdlib -Tport/stm32f042k6.ld -Wl,--gc-sections -Wl,-Map=$(BUILD)/firmware.map

.PHONY: all clean size FORCE
all: $(BUILD)/firmware.bin $(BUILD)/firmware.hex size

$(BUILD)/build_id: FORCE
	@mkdir -p $(BUILD)
	@echo $(BUILD_ID) $(BAUD) $(SERVO_BAUD_REGISTER) | cmp -s - $@ || \
		echo $(BUILD_ID) $(BAUD) $(SERVO_BAUD_REGISTER) > $@

$(BUILD)/firmware.elf: $(CORE) $(PORT) $(wildcard core/*.h port/*.h port/include/*.h) port/stm32f042k6.ld Makefile $(BUILD)/build_id
	@$(if $(and $(GIT_ID),$(MODIFIED)),echo "firmware sources differ from commit $(GIT_ID): build id 0 (unknown)")
	$(CC) $(CFLAGS) $(CORE) $(PORT) $(LDFLAGS) -lgcc -o $@

$(BUILD)/firmware.bin: $(BUILD)/firmware.elf
	$(OBJCOPY) -O binary $< $@

$(BUILD)/firmware.hex: $(BUILD)/firmware.elf
	$(OBJCOPY) -O ihex $< $@

# flash = .isr_vector + .text + .data (its initial values); RAM = .data + .bss + the stack
size: $(BUILD)/firmware.elf
	@$(SIZE) -A $< | awk ' \
		/^\.isr_vector|^\.text/ { flash += $$2 } \
		/^\.data/ { flash += $$2; ram += $$2 } \
		/^\.bss|^\.stack/ { ram += $$2 } \
		END { printf "flash: %d of 32768 bytes (%.1f %%; the last 1 KB page is the magnet record)\n", flash, 100 * flash / 32768; \
		      printf "RAM:   %d of 6144 bytes (%.1f %%, with a 1 KB stack)\n", ram, 100 * ram / 6144 }'

clean:
	rm -rf $(BUILD)
