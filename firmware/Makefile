# The C tile core: host tools and tests, the host array program, the Cortex-M7 build.
#   make -C firmware tools       codec tool, kinematics tool, unit tests (system cc)
#   make -C firmware host        the R×C array program behind a pty (host/)
#   make -C firmware fuzz        the decoder fuzzer under ASan + UBSan
#   make -C firmware test        build and run the C unit tests
#   make -C firmware arm         cross-compile the core for Cortex-M7 and print sizes
# Everything is built under $(OUT) (default ../out/firmware, git-ignored).
CC      ?= cc
OUT     ?= $(abspath ../out/firmware)
WARN    := -std=c99 -Wall -Wextra -Werror -Wdouble-promotion -Wconversion -Wshadow \
           -Wstrict-prototypes -Wmissing-prototypes -pedantic
CFLAGS  ?= -O2 -g
ALL_CFLAGS := $(WARN) $(CFLAGS)
SAN     := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

CORE_SRC := $(wildcard core/*.c) core/generated/tn_catalogue.c
CODEC_SRC := core/tn_frame.c core/tn_cobs.c core/tn_crc32.c core/tn_msgpack.c \
             core/generated/tn_catalogue.c
TEST_SUPPORT := tests/tn_rng.c core/generated/tn_catalogue_random.c
HEADERS := $(wildcard core/*.h core/generated/*.h tests/*.h host/*.h)
HOST_SRC := $(wildcard host/*.c)

.PHONY: all tools host fuzz test arm teensy-check clean codec-tool kin-tool test-core bench-tool

all: tools host

tools: $(OUT)/codec_tool $(OUT)/kin_tool $(OUT)/test_core

host: $(OUT)/tilenet-fw-host

codec-tool: $(OUT)/codec_tool

kin-tool: $(OUT)/kin_tool

test-core: $(OUT)/test_core

bench-tool: $(OUT)/bench_tool

fuzz: $(OUT)/fuzz_decoder

$(OUT)/codec_tool: tests/codec_tool.c $(CODEC_SRC) $(TEST_SUPPORT) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) -o $@ tests/codec_tool.c $(CODEC_SRC) $(TEST_SUPPORT)

$(OUT)/fuzz_decoder: tests/fuzz_decoder.c $(CODEC_SRC) $(TEST_SUPPORT) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) $(SAN) -o $@ tests/fuzz_decoder.c $(CODEC_SRC) $(TEST_SUPPORT)

$(OUT)/kin_tool: tests/kin_tool.c $(CORE_SRC) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) -o $@ tests/kin_tool.c $(CORE_SRC) -lm

$(OUT)/test_core: tests/test_core.c $(CORE_SRC) $(TEST_SUPPORT) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) -o $@ tests/test_core.c $(CORE_SRC) $(TEST_SUPPORT) -lm

$(OUT)/bench_tool: tests/bench_tool.c $(CORE_SRC) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) -D_POSIX_C_SOURCE=200809L -o $@ tests/bench_tool.c $(CORE_SRC) -lm

$(OUT)/tilenet-fw-host: $(HOST_SRC) $(CORE_SRC) $(HEADERS) | $(OUT)
	$(CC) $(ALL_CFLAGS) -D_XOPEN_SOURCE=600 -D_DEFAULT_SOURCE -o $@ $(HOST_SRC) $(CORE_SRC) -lm -lpthread

test: $(OUT)/test_core
	$(OUT)/test_core

# ---- Cortex-M7 (Teensy 4.x): Debian's gcc-arm-none-eabi, newlib ----
ARM_CC   ?= arm-none-eabi-gcc
ARM_SIZE ?= arm-none-eabi-size
ARM_FLAGS := -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -Os \
             -ffunction-sections -fdata-sections $(WARN)
ARM_OBJ := $(patsubst %.c,$(OUT)/arm/%.o,$(CORE_SRC) target/arm_image.c)

arm: $(OUT)/arm/tile.elf
	$(ARM_SIZE) -A $(OUT)/arm/tile.elf | grep -E '^(section|\.text|\.data|\.bss|\.rodata)'
	$(ARM_SIZE) $(OUT)/arm/tile.elf

$(OUT)/arm/%.o: %.c $(HEADERS) target/arm_image.h
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_FLAGS) -c -o $@ $<

$(OUT)/arm/tile.elf: $(ARM_OBJ)
	$(ARM_CC) $(ARM_FLAGS) -Wl,--gc-sections --specs=nosys.specs -o $@ $(ARM_OBJ) -lm

# The Teensy glue against stub headers of the Arduino/SimpleFOC API it calls: with the
# host C++ compiler (always) and arm-none-eabi-g++ for Cortex-M7 (when installed).
CXX      ?= c++
ARM_CXX  ?= arm-none-eabi-g++
GLUE_FLAGS := -std=c++17 -Wall -Wextra -Werror -Wdouble-promotion -Wconversion -Wshadow \
              -Itarget/teensy/stubs -Icore
teensy-check: | $(OUT)
	$(CXX) $(GLUE_FLAGS) -fsyntax-only target/teensy/src/main.cpp
	@if command -v $(ARM_CXX) >/dev/null; then \
	  $(ARM_CXX) $(GLUE_FLAGS) -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb \
	    -fno-exceptions -fno-rtti -c -o $(OUT)/teensy_main.o target/teensy/src/main.cpp && \
	  echo "teensy glue: compiled for Cortex-M7 against the stubs"; \
	else echo "teensy glue: $(ARM_CXX) not installed, host syntax check only"; fi

$(OUT):
	mkdir -p $(OUT)

clean:
	rm -rf $(OUT)
