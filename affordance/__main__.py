from affordance.cli import main

main()
