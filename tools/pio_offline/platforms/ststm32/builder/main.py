"""SCons builder of the offline ststm32 platform: bare-metal Cortex-M images, Debian's toolchain."""

import shutil

from SCons.Script import AlwaysBuild, Default, DefaultEnvironment

env = DefaultEnvironment()
board = env.BoardConfig()
cpu_flag = "-mcpu=%s" % board.get("build.cpu")

env.Replace(
    AR="arm-none-eabi-gcc-ar",
    AS="arm-none-eabi-as",
    CC="arm-none-eabi-gcc",
    CXX="arm-none-eabi-g++",
    GDB="arm-none-eabi-gdb",
    OBJCOPY="arm-none-eabi-objcopy",
    RANLIB="arm-none-eabi-gcc-ranlib",
    SIZETOOL="arm-none-eabi-size",
    ARFLAGS=["rc"],
    PROGNAME="firmware",
    PROGSUFFIX=".elf",
    # What PlatformIO's size check counts as flash (program) and RAM (data), as the real
    # platform does; .noinit and .stack are RAM too.
    SIZEPROGREGEXP=r"^(?:\.isr_vector|\.text|\.data|\.rodata|\.text.align|\.ARM.exidx)\s+(\d+).*",
    SIZEDATAREGEXP=r"^(?:\.data|\.bss|\.noinit|\.stack)\s+(\d+).*",
    SIZECHECKCMD="$SIZETOOL -A -d $SOURCES",
    SIZEPRINTCMD="$SIZETOOL -B -d $SOURCES",
)

# The same defaults as the real platform's bare-metal (no framework) build. FPU flags are the
# project's business (they must reach compiler and linker alike; see tools/stm32_linkflags.py).
env.Append(
    ASFLAGS=["-mthumb", cpu_flag],
    ASPPFLAGS=["-x", "assembler-with-cpp"],
    CCFLAGS=["-Os", "-ffunction-sections", "-fdata-sections", "-Wall", "-mthumb", cpu_flag],
    CXXFLAGS=["-fno-rtti", "-fno-exceptions"],
    CPPDEFINES=[("F_CPU", "$BOARD_F_CPU")],
    LINKFLAGS=["-Os", "-Wl,--gc-sections,--relax", "-mthumb", cpu_flag],
    LIBS=["c", "gcc", "m", "stdc++"],
)

elf = env.BuildProgram()
binary = env.Command(
    "$BUILD_DIR/${PROGNAME}.bin",
    elf,
    env.VerboseAction("$OBJCOPY -O binary $SOURCE $TARGET", "Building $TARGET"),
)

size = env.Alias("size", elf, env.VerboseAction("$SIZEPRINTCMD", "Calculating size $SOURCE"))
AlwaysBuild(size)


def upload(target, source, env):
    """Flash the image through the board's ST-LINK with whichever tool is installed."""
    image_bin = str(source[0])
    image_elf = image_bin[: -len(".bin")] + ".elf"
    if shutil.which("st-flash"):
        command = "st-flash --reset write %s 0x08000000" % image_bin
    elif shutil.which("openocd"):
        command = (
            'openocd -f interface/stlink.cfg -f target/stm32f4x.cfg '
            '-c "program %s verify reset exit"' % image_elf
        )
    else:
        print("upload: neither st-flash nor openocd is installed "
              "(apt-get install -y stlink-tools, or openocd)")
        return 1
    return env.Execute(command)


upload_target = env.Alias("upload", binary, env.VerboseAction(upload, "Uploading $SOURCE"))
AlwaysBuild(upload_target)

Default([binary, size])
