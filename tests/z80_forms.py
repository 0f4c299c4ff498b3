"""Every documented Z-80 instruction form, as source lines (operands chosen per form)."""

R8 = ["b", "c", "d", "e", "h", "l", "a"]
RP = ["bc", "de", "hl", "sp"]
IDX = ["(ix+5)", "(iy-3)"]
CONDS = ["nz", "z", "nc", "c", "po", "pe", "p", "m"]
ALU = ["add a,", "adc a,", "sub", "sbc a,", "and", "xor", "or", "cp"]


def documented_forms() -> list[str]:
    f: list[str] = []
    # 8-bit loads
    f += [f"ld {d},{s}" for d in R8 for s in R8]
    f += [f"ld {r},0x12" for r in R8] + [f"ld {r},(hl)" for r in R8]
    f += [f"ld (hl),{r}" for r in R8] + ["ld (hl),0x34"]
    f += [f"ld {r},{x}" for r in R8 for x in IDX] + [f"ld {x},{r}" for r in R8 for x in IDX]
    f += [f"ld {x},0x56" for x in IDX]
    f += ["ld a,(bc)", "ld a,(de)", "ld a,(0x1234)", "ld (bc),a", "ld (de),a", "ld (0x1234),a"]
    f += ["ld a,i", "ld a,r", "ld i,a", "ld r,a"]
    # 16-bit loads
    f += [f"ld {r},0x1234" for r in (*RP, "ix", "iy")]
    f += [f"ld {r},(0x1234)" for r in (*RP, "ix", "iy")]
    f += [f"ld (0x1234),{r}" for r in (*RP, "ix", "iy")]
    f += ["ld sp,hl", "ld sp,ix", "ld sp,iy"]
    f += [f"{op} {r}" for op in ("push", "pop") for r in ("bc", "de", "hl", "af", "ix", "iy")]
    # exchange, block transfer and search
    f += ["ex de,hl", "ex af,af'", "exx", "ex (sp),hl", "ex (sp),ix", "ex (sp),iy"]
    f += ["ldi", "ldir", "ldd", "lddr", "cpi", "cpir", "cpd", "cpdr"]
    # 8-bit arithmetic and logic
    for op in ALU:
        f += [f"{op} {s}".replace(", ", ",") for s in (*R8, "0x12", "(hl)", *IDX)]
    f += [f"{op} {s}" for op in ("inc", "dec") for s in (*R8, "(hl)", *IDX)]
    # general purpose and CPU control
    f += ["daa", "cpl", "neg", "ccf", "scf", "nop", "halt", "di", "ei", "im 0", "im 1", "im 2"]
    # 16-bit arithmetic
    f += [f"add hl,{r}" for r in RP] + [f"adc hl,{r}" for r in RP] + [f"sbc hl,{r}" for r in RP]
    f += [f"add ix,{r}" for r in ("bc", "de", "ix", "sp")]
    f += [f"add iy,{r}" for r in ("bc", "de", "iy", "sp")]
    f += [f"{op} {r}" for op in ("inc", "dec") for r in (*RP, "ix", "iy")]
    # rotate and shift
    f += ["rlca", "rla", "rrca", "rra", "rld", "rrd"]
    for op in ("rlc", "rl", "rrc", "rr", "sla", "sra", "srl"):
        f += [f"{op} {s}" for s in (*R8, "(hl)", *IDX)]
    # bit set, reset and test
    for op in ("bit", "set", "res"):
        f += [f"{op} {b},{s}" for b in range(8) for s in (*R8, "(hl)", *IDX)]
    # jumps
    f += ["jp 0x1234"] + [f"jp {c},0x1234" for c in CONDS]
    f += ["jr $+10", "jr c,$-6", "jr nc,$+2", "jr z,$+0x20", "jr nz,$-0x40"]
    f += ["jp (hl)", "jp (ix)", "jp (iy)", "djnz $-2"]
    # call and return
    f += ["call 0x1234"] + [f"call {c},0x1234" for c in CONDS]
    f += ["ret"] + [f"ret {c}" for c in CONDS] + ["reti", "retn"]
    f += [f"rst 0x{p:02x}" for p in range(0, 0x40, 8)]
    # input and output
    f += ["in a,(0x12)"] + [f"in {r},(c)" for r in R8] + ["ini", "inir", "ind", "indr"]
    f += ["out (0x12),a"] + [f"out (c),{r}" for r in R8] + ["outi", "otir", "outd", "otdr"]
    return f
