"""The structs of the generated header as data: their fields, their C text and their size under each ABI."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Abi:
    """Size and alignment of the C types the header uses, on one data model."""

    name: str
    machines: str  # what uses this data model, for the header's comment
    pointer: int
    int64_align: int
    double_align: int

    def size_align(self, ctype: str) -> tuple[int, int]:
        """(sizeof, _Alignof) of a field type: a pointer, or one of the fixed-width and real types."""
        if ctype.endswith("*"):
            return self.pointer, self.pointer
        if ctype in ("int64_t", "uint64_t"):
            return 8, self.int64_align
        if ctype == "double":
            return 8, self.double_align
        if ctype in ("int32_t", "uint32_t", "float", "int"):
            return 4, 4
        raise ValueError(f"no layout for the C type {ctype!r}")


#: x86-64 System V and AArch64: 8-byte pointers, 8-byte aligned int64 and double.
LP64 = Abi("LP64", "x86-64, AArch64", 8, 8, 8)
#: The ARM EABI (AAPCS) of arm-none-eabi: 4-byte pointers, int64 and double aligned on 8 bytes.
ILP32 = Abi("ILP32", "Cortex-M, arm-none-eabi", 4, 8, 8)
ABIS = (LP64, ILP32)


@dataclass(frozen=True)
class Field:
    """One member of a struct: ``ctype name[count];`` (no brackets when ``count`` is None)."""

    ctype: str
    name: str
    count: int | str | None  # a number, or a macro naming one (then ``length`` holds its value)
    length: int
    comment: str

    def declaration(self) -> str:
        star = self.ctype.endswith("*")
        space = "" if star else " "
        dims = "" if self.count is None else f"[{self.count}]"
        return f"{self.ctype}{space}{self.name}{dims};"


def field(ctype: str, name: str, comment: str, count: int | str | None = None, length: int = 1) -> Field:
    """A member; ``count`` the array size as written in C, ``length`` its value."""
    if count is not None and isinstance(count, int):
        length = count
    return Field(ctype, name, count, length, comment)


def size_of(fields: list[Field], abi: Abi, typedefs: dict[str, str] | None = None) -> int:
    """sizeof the struct of these members in this order: each aligned, the end padded to the largest alignment.

    ``typedefs`` resolves a type name of the header (``cmg_rotor_real``) to a C type (``float``);
    a pointer is a pointer whatever it points to.
    """
    typedefs = typedefs or {}
    offset, largest = 0, 1
    for f in fields:
        size, align = abi.size_align(typedefs.get(f.ctype, f.ctype))
        offset = (offset + align - 1) // align * align + size * f.length
        largest = max(largest, align)
    return (offset + largest - 1) // largest * largest


def members_text(fields: list[Field]) -> str:
    """A struct's members, one a line, each comment aligned after its member (``templates/struct.h.tmpl`` holds the
    struct around them)."""
    decls = [f.declaration() for f in fields]
    width = max(len(d) for d in decls) + 1
    return "\n".join(f"  {d:<{width}}/* {f.comment} */" for d, f in zip(decls, fields, strict=True))
