# A batch of captures as a Kubernetes Indexed Job, with nothing but `manipulens assess --shard`
# and the batch index: pod i (JOB_COMPLETION_INDEX, 0-based) assesses share i + 1 of SHARDS
# (--shard is 1-based), no coordinator. Captures and output are on a shared volume (here a
# ReadWriteMany claim `manipulens-data` mounted at /data). Set the image, SHARDS (= completions)
# and the paths, then
#
#   kubectl apply -f scripts/k8s-indexed-job.yaml
#
# and once the Job has finished, merge the shards' indexes into /data/out/index.json and
# /data/out/compare.html (from any pod or machine that mounts the volume):
#
#   manipulens report --compare /data/out/index-*-of-4.json -o /data/out
#
# A pod that dies is retried (backoffLimitPerIndex) and resumes: its finished logs are kept.
# Exit status 3 means some capture of that share failed (the index says which): retrying
# would not help, so that index is marked failed at once (podFailurePolicy).
apiVersion: batch/v1
kind: Job
metadata:
  name: manipulens-batch
spec:
  completionMode: Indexed
  completions: 4          # = SHARDS
  parallelism: 4
  backoffLimitPerIndex: 2
  podFailurePolicy:
    rules:
      - action: FailIndex
        onExitCodes:
          containerName: assess
          operator: In
          values: [3]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: assess
          image: registry.example.org/manipulens:latest   # manipulens and ONNX Runtime
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec "${MANIPULENS:-manipulens}" assess "$CAPTURES" --recursive -o "$OUT"
              $ASSESS_OPTIONS --jobs "$JOBS" --threads "$THREADS"
              --shard "$((JOB_COMPLETION_INDEX + 1))/$SHARDS"
          env:
            - name: SHARDS
              value: "4"
            - name: CAPTURES
              value: /data/captures
            - name: OUT
              value: /data/out
            - name: ASSESS_OPTIONS       # more assess options, split at spaces
              value: "--arm both"
            - name: JOBS
              value: "1"
            - name: THREADS
              value: "4"
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: manipulens-data
