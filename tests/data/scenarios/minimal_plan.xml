<!-- placeholder plan file: the scenario loader only checks that it exists -->
<plan/>
