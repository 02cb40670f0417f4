from shapeflow.cli.main import main

main()
