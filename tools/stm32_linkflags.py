"""PlatformIO pre: script of the STM32F4 envs: link with the same FPU ABI the code is compiled for.

-mfpu/-mfloat-abi in build_flags reach the compiler but not the linker (PlatformIO sorts them
into CCFLAGS only, with the real ststm32 platform as with the offline one), and a hard-float
object linked against soft-float libraries fails. So they are appended to LINKFLAGS here, with:
- --specs=nano.specs: newlib-nano, the small C library (printf-free, no heap use by us);
- -nostartfiles: the port has its own startup (firmware/ports/stm32f4/startup.c);
- the port folder on the library path, so its linker scripts can INCLUDE the shared sections;
- a map file beside firmware.elf, for looking up where the bytes went.
"""

import os

Import("env")  # noqa: F821  (SCons injects Import into extra scripts)

FPU_FLAGS = ["-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]

port_dir = os.path.join(env.subst("$PROJECT_DIR"), "firmware", "ports", "stm32f4")  # noqa: F821
env.Append(  # noqa: F821
    LINKFLAGS=FPU_FLAGS + ["--specs=nano.specs", "-nostartfiles", "-Wl,-Map,${BUILD_DIR}/firmware.map"],
    LIBPATH=[port_dir],
)
