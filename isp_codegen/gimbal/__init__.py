"""A gimbal: its file, its derived functions and its model, and the line-of-sight reference.

``gimbal_file`` reads and checks a gimbal file (or a preset of ``isp_codegen/gimbals``);
``gimbal_functions`` derives its CasADi functions on first use and caches them;
``gimbal_model`` is the one model every run flies (:func:`.gimbal_model.gimbal_model`:
joints, bodies, mass matrix, law defaults); ``reference`` the joint angles that hold
the line of sight. Nothing here imports the closed loop (``reference`` takes only the
RK4 step, ``loop.integrate``).
"""
