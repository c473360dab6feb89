from gearcm.pipelines.cli import main

main()
