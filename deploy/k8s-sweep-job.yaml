# Kubernetes Indexed Job: pod i runs shard i of N (JOB_COMPLETION_INDEX is set by
# Kubernetes; STICKSLIP_SHARD_COUNT must equal `completions`). Shards land on a shared
# volume; merge them afterwards with `stickslip merge /data/part-*.csv --out /data/map.csv`.
apiVersion: batch/v1
kind: Job
metadata:
  name: stickslip-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: your-registry/stickslip:latest   # an image with the stickslip binary and scenarios/
          resources:
            requests: { cpu: "2", memory: "512Mi" }
          env:
            - name: STICKSLIP_SHARD_COUNT
              value: "16"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              stickslip sweep scenarios/paper-fig3-u7.4.toml
              --grid controller.u=7.2:8.4:100 --grid operation.wob=60:140:100
              --jobs 2 --out /data/part-${JOB_COMPLETION_INDEX}.csv
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: stickslip-sweeps }
