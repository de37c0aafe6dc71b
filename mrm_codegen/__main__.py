from mrm_codegen.cli import main
from mrm_codegen.interrupts import forget_caught_interrupts

code = main()
forget_caught_interrupts()  # else an interrupt caught inside an exec'd string would exit -2 instead of 130
raise SystemExit(code)
